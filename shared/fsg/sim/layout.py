"""The cell's layout in the world frame (z up, metres; table top z = 0): the table slab, the
basket, the drop area and the overhead camera (at (0, 0, 1.0) looking straight down: optical
x = world +x, optical y = world -y, optical z = world -z; 640 x 480 `fsg.geometry.D435_640x480`)."""

from __future__ import annotations

import numpy as np

from ..geometry import CameraIntrinsics, D435_640x480, PinholeCamera

WORKSPACE_HALF = 0.15  # the drop area: |x|, |y| <= this (m)
TABLE_HALF = (0.70, 0.50, 0.025)  # half extents of the table slab (m), its top at z = 0
BASKET_CENTER = (0.0, 0.40, 0.0)  # centre of the basket's floor (m)
BASKET_INNER = 0.20  # inner side of the square basket (m)
BASKET_WALL_H = 0.08  # height of its walls (m)
BASKET_WALL_T = 0.01  # thickness of its walls (m)
CAMERA_POS = (0.0, 0.0, 1.0)  # the overhead camera's optical centre (m)


def default_camera(height: float = CAMERA_POS[2], intrinsics: CameraIntrinsics = D435_640x480) -> PinholeCamera:
    """The overhead camera of the layout: p_world = T @ p_camera."""
    T = np.eye(4)
    T[:3, :3] = np.array([[1.0, 0, 0], [0, -1.0, 0], [0, 0, -1.0]])  # columns: camera axes in world
    T[:3, 3] = (CAMERA_POS[0], CAMERA_POS[1], height)
    return PinholeCamera(intrinsics, T)
