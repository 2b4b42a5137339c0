"""The simulated world's table plane (world z = 0) seen from a camera: the one conversion that
the scene, the randomised world and the labels share."""

from __future__ import annotations

import numpy as np

from ..geometry import PinholeCamera, TablePlane


def plane_world_to_camera(camera: PinholeCamera) -> TablePlane:
    """The world plane z = 0 expressed in the camera frame (n . p + d = 0, metres)."""
    R, t = camera.T_world_camera[:3, :3], camera.T_world_camera[:3, 3]
    n_c = R.T @ np.array([0.0, 0.0, 1.0])
    d = float(t[2])  # height of the camera above z = 0: n_w . t + 0
    return TablePlane(tuple(n_c), d)
