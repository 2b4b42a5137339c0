"""One training / test example in the network view (`GraspSample`) and the step that makes it
from a full RGB-D frame: the service's own pre-processing (fsg.preprocess.preprocess_view) in the
network view (fsg.view). Readers of datasets (fsg.train.datasets, fsg.train.sim_samples) build on it.
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass, field

import numpy as np

from fsg.geometry import CameraIntrinsics, GraspRectangle
from fsg.preprocess import Roi, preprocess_view
from fsg.view import NetworkView, crop_view

CROP_X0, CROP_Y0, CROP_SIZE = 170, 90, 300  # the plain centred crop of a 640 x 480 frame (px)
SIM_ROI = Roi(CROP_X0, CROP_Y0, CROP_SIZE)


@dataclass
class GraspSample:
    """One training / test example in the 300 x 300 crop frame.

    rgb: (300, 300, 3) uint8 or None; depth: (300, 300) float32 metres, filtered + inpainted;
    rects: grasp rectangles (crop pixels); heights_m: object height above the table at each
    rectangle (metres) or None; categories: per rectangle, the object's categories;
    height_map_m: optional (300, 300) true height map (metres above the table); glass_mask:
    optional (300, 300) bool, the pixels of transparent objects (synthetic scenes; what
    `augment.erase_glass` blanks).
    """

    rgb: np.ndarray | None
    depth: np.ndarray
    rects: list[GraspRectangle]
    heights_m: list[float] | None = None
    categories: list[tuple[str, ...]] = field(default_factory=list)
    object_ids: list[int] = field(default_factory=list)
    height_map_m: np.ndarray | None = None
    scene_id: str = ""
    intrinsics: CameraIntrinsics | None = None  # of the network view (None: D435 crop at 170, 90)
    glass_mask: np.ndarray | None = None


def split_indices(n: int, val_fraction: float, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """(train, validation) indices (sorted) into a list of n samples: a training run's split
    (`fsg train`, TrainConfig.val_fraction and .seed); `fsg eval --part` scores either part."""
    perm = np.random.default_rng(seed).permutation(n)
    n_val = max(1, int(round(n * val_fraction))) if n > 1 and val_fraction > 0 else 0
    return np.sort(perm[n_val:]), np.sort(perm[:n_val])


def shift_rects(rects: Iterable[GraspRectangle], dx: float, dy: float, scale: float = 1.0) -> list[GraspRectangle]:
    """Rectangles moved by (-dx, -dy) (into a crop at (dx, dy)) and then scaled by `scale`."""
    return [GraspRectangle((r.points - np.array([dx, dy])) * scale) for r in rects]


def sample_from_view(rgb: np.ndarray | None, depth_m: np.ndarray, rects_full: list[GraspRectangle],
                     view: NetworkView, **kw) -> GraspSample:
    """Full-frame RGB-D + rectangles (full-image pixels) -> a GraspSample in the network view
    (fsg.view: a plain crop or the metric, rectified view), pre-processed as the service does."""
    pre = preprocess_view(rgb, depth_m, view, spec={"channels": ["depth"]})
    rgb_v = None if rgb is None else np.ascontiguousarray(pre.rgb_crop)
    rects = [GraspRectangle(p) for p in view.rects_to_view(np.array([r.points for r in rects_full]))] \
        if rects_full else []
    return GraspSample(rgb_v, pre.depth_filled.astype(np.float32), rects, intrinsics=view.intrinsics, **kw)


def sample_from_frame(rgb: np.ndarray | None, depth_m: np.ndarray, rects_full: list[GraspRectangle],
                      roi: Roi = SIM_ROI, intrinsics: CameraIntrinsics | None = None, **kw) -> GraspSample:
    """Full-frame RGB-D + rectangles (full-image pixels) -> a GraspSample in the plain crop `roi`."""
    from fsg.geometry import D435_640x480

    h, w = np.asarray(depth_m).shape[:2]
    k = intrinsics or CameraIntrinsics(D435_640x480.fx, D435_640x480.fy, D435_640x480.cx, D435_640x480.cy, w, h)
    return sample_from_view(rgb, depth_m, rects_full, crop_view(k, roi.x0, roi.y0, roi.size), **kw)
