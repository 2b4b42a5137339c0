"""The simulated world's table plane (world z = 0) seen from a camera: the one conversion that
the scene, the randomised world and the labels share, and the height of each pixel above it."""

from __future__ import annotations

import numpy as np

from ..geometry import PinholeCamera, TablePlane


def plane_world_to_camera(camera: PinholeCamera) -> TablePlane:
    """The world plane z = 0 expressed in the camera frame (n . p + d = 0, metres)."""
    R, t = camera.T_world_camera[:3, :3], camera.T_world_camera[:3, 3]
    n_c = R.T @ np.array([0.0, 0.0, 1.0])
    d = float(t[2])  # height of the camera above z = 0: n_w . t + 0
    return TablePlane(tuple(n_c), d)


def table_height_image(camera: PinholeCamera, depth: np.ndarray) -> np.ndarray:
    """Height (m, float32) above the world plane z = 0 of each pixel's point at `depth` (m)."""
    vv, uu = np.mgrid[0:depth.shape[0], 0:depth.shape[1]]
    return plane_world_to_camera(camera).height_of(camera.deproject(uu, vv, depth)).astype(np.float32)
