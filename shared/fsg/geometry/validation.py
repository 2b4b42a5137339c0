"""Invalid geometric input: the error every geometry check raises, and the checks of a rigid
transform (4 x 4, metres) and of a depth image (metres, invalid pixels as NaN)."""

from __future__ import annotations

import numpy as np


class GeometryError(ValueError):
    """Invalid geometric input (non-finite intrinsics, non-rigid transform, empty image...)."""


def check_rigid(T, name: str = "T_world_camera", tol: float = 1e-4) -> np.ndarray:
    """Validate a 4x4 rigid transform (rotation orthonormal with det +1, last row 0 0 0 1)."""
    M = np.asarray(T, dtype=np.float64)
    if M.shape != (4, 4):
        raise GeometryError(f"{name} must be a 4x4 matrix, got shape {M.shape}")
    if not np.all(np.isfinite(M)):
        raise GeometryError(f"{name} must be finite")
    R = M[:3, :3]
    if not np.allclose(M[3], [0, 0, 0, 1], atol=tol):
        raise GeometryError(f"{name} last row must be [0, 0, 0, 1], got {M[3].tolist()}")
    if not np.allclose(R @ R.T, np.eye(3), atol=tol) or abs(np.linalg.det(R) - 1.0) > tol:
        raise GeometryError(f"{name} is not rigid: its rotation is not orthonormal with det +1")
    return M


def validate_depth(depth, name: str = "depth") -> np.ndarray:
    """Return a float64 (H, W) depth in metres with invalid pixels (<= 0, NaN, inf) as NaN."""
    d = np.asarray(depth)
    if d.ndim != 2 or d.size == 0 or min(d.shape) == 0:
        raise GeometryError(f"{name} must be a non-empty 2-D image, got shape {d.shape}")
    d = d.astype(np.float64, copy=True)
    d[~np.isfinite(d) | (d <= 0)] = np.nan
    return d
