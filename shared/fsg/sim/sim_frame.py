"""What one capture of the simulated camera holds (`SimWorld.capture`): images, camera, table
plane and the visible objects."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..geometry import PinholeCamera, TablePlane
from .objects import ObjectSpec


@dataclass
class VisibleObject:
    """An object in a captured frame: body id, its spec, its pixel count and true max height (m)."""

    body_id: int
    spec: ObjectSpec
    pixels: int
    max_height_m: float

    @property
    def categories(self) -> frozenset:
        return self.spec.categories


@dataclass
class SimFrame:
    """One capture. rgb (H, W, 3) uint8; depth (H, W) float32 metres along the optical axis, the
    fuzzy sensor output (0 = invalid); depth_ideal (H, W) float32 true depth; seg (H, W) int32
    body id per pixel (-1 background, the table / basket ids are in `static_ids`); camera with
    T_world_camera; table_plane in the camera frame; objects: the visible objects."""

    rgb: np.ndarray
    depth: np.ndarray
    depth_ideal: np.ndarray
    seg: np.ndarray
    camera: PinholeCamera
    table_plane: TablePlane
    objects: list[VisibleObject] = field(default_factory=list)
    static_ids: tuple[int, ...] = ()
    sensor: str = "fuzzy"

    def object(self, body_id: int) -> VisibleObject:
        for o in self.objects:
            if o.body_id == body_id:
                return o
        raise KeyError(f"body {body_id} is not visible in this frame")
