"""OpenGL matrices of a pinhole camera for PyBullet's renderer, and its depth buffer in metres.

The projection is built from the pinhole intrinsics (pixels) so that a world point projects to
exactly the pixel `PinholeCamera.world_to_pixel` gives (pixel centres at integer coordinates).
"""

from __future__ import annotations

import numpy as np

from ..geometry import CameraIntrinsics, PinholeCamera

NEAR, FAR = 0.05, 3.0  # clipping planes of the renders, metres along the optical axis


def projection_matrix(k: CameraIntrinsics, near: float = NEAR, far: float = FAR) -> np.ndarray:
    """OpenGL projection (row-major 4x4) equivalent to the pinhole intrinsics (pixel centres at ints).

    The principal-point terms are calibrated against TinyRenderer's rasteriser (it samples
    columns at integer x and flips rows with a one-pixel offset): with them, the centroid of a
    rendered patch matches `PinholeCamera.world_to_pixel` to < 0.05 px on average
    (tests/sim/test_camera.py).
    """
    W, H = float(k.width), float(k.height)
    return np.array([
        [2 * k.fx / W, 0.0, 1.0 - 2 * k.cx / W, 0.0],
        [0.0, 2 * k.fy / H, (2 * k.cy + 2) / H - 1.0, 0.0],
        [0.0, 0.0, -(far + near) / (far - near), -2 * far * near / (far - near)],
        [0.0, 0.0, -1.0, 0.0],
    ])


def view_matrix(camera: PinholeCamera) -> np.ndarray:
    """OpenGL view matrix (row-major 4x4): world -> GL camera (x right, y up, looking along -z)."""
    T_gl = camera.T_world_camera @ np.diag([1.0, -1.0, -1.0, 1.0])
    return np.linalg.inv(T_gl)


def depth_buffer_to_metres(buf: np.ndarray, near: float = NEAR, far: float = FAR) -> np.ndarray:
    """OpenGL depth buffer (0..1) -> depth along the optical axis (metres), float32."""
    b = np.asarray(buf, dtype=np.float64)
    return (far * near / (far - (far - near) * b)).astype(np.float32)
