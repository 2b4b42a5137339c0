"""The pinhole camera: intrinsics (pixels) and the camera-to-world extrinsic (4 x 4, metres).

Camera frame: OpenCV optical frame (x right, y down, z forward), metres; p_world = T @ p_camera.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from .validation import GeometryError, check_rigid, validate_depth


@dataclass(frozen=True)
class CameraIntrinsics:
    """Pinhole intrinsics in pixels; depth_scale: metres per unit of a uint16 depth image."""

    fx: float
    fy: float
    cx: float
    cy: float
    width: int = 640
    height: int = 480
    depth_scale: float = 0.001

    def __post_init__(self):
        for name in ("fx", "fy", "cx", "cy", "depth_scale"):
            v = getattr(self, name)
            if not isinstance(v, (int, float, np.floating, np.integer)) or not math.isfinite(v):
                raise GeometryError(f"camera.{name} must be a finite number, got {v!r}")
        for name in ("fx", "fy", "depth_scale"):
            if getattr(self, name) <= 0:
                raise GeometryError(f"camera.{name} must be > 0, got {getattr(self, name)}")
        if int(self.width) <= 0 or int(self.height) <= 0:
            raise GeometryError(f"camera image size must be positive, got {self.width}x{self.height}")

    @property
    def K(self) -> np.ndarray:
        return np.array([[self.fx, 0, self.cx], [0, self.fy, self.cy], [0, 0, 1.0]])

    def cropped(self, x0: int, y0: int, width: int, height: int) -> CameraIntrinsics:
        """Intrinsics of the crop whose top-left corner is (x0, y0) of this image."""
        return CameraIntrinsics(self.fx, self.fy, self.cx - x0, self.cy - y0, width, height, self.depth_scale)


# D435 colour stream at 640 x 480 (one calibrated unit).
D435_640x480 = CameraIntrinsics(fx=609.7, fy=608.6, cx=324.0, cy=227.5, width=640, height=480, depth_scale=0.001)


@dataclass(frozen=True)
class PinholeCamera:
    """Intrinsics plus the camera-to-world extrinsic (4x4, p_world = T @ p_camera)."""

    intrinsics: CameraIntrinsics
    T_world_camera: np.ndarray = field(default_factory=lambda: np.eye(4))

    def __post_init__(self):
        object.__setattr__(self, "T_world_camera", check_rigid(self.T_world_camera))

    @property
    def T_camera_world(self) -> np.ndarray:
        R, t = self.T_world_camera[:3, :3], self.T_world_camera[:3, 3]
        M = np.eye(4)
        M[:3, :3] = R.T
        M[:3, 3] = -R.T @ t
        return M

    def deproject(self, u, v, depth) -> np.ndarray:
        """Pixels (u = x, v = y) and depth (metres along the optical axis) -> camera points (..., 3)."""
        k = self.intrinsics
        u, v, z = np.broadcast_arrays(np.asarray(u, float), np.asarray(v, float), np.asarray(depth, float))
        return np.stack([(u - k.cx) * z / k.fx, (v - k.cy) * z / k.fy, z], axis=-1)

    def project(self, points_camera) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Camera points (..., 3) -> (u, v, depth). Points must be in front of the camera (z > 0)."""
        p = np.asarray(points_camera, dtype=np.float64)
        z = p[..., 2]
        if np.any(z <= 0):
            raise GeometryError("cannot project points at or behind the camera (z <= 0)")
        k = self.intrinsics
        return k.fx * p[..., 0] / z + k.cx, k.fy * p[..., 1] / z + k.cy, z

    def camera_to_world(self, points_camera) -> np.ndarray:
        p = np.asarray(points_camera, dtype=np.float64)
        return p @ self.T_world_camera[:3, :3].T + self.T_world_camera[:3, 3]

    def world_to_camera(self, points_world) -> np.ndarray:
        p = np.asarray(points_world, dtype=np.float64)
        M = self.T_camera_world
        return p @ M[:3, :3].T + M[:3, 3]

    def pixel_to_world(self, u, v, depth) -> np.ndarray:
        return self.camera_to_world(self.deproject(u, v, depth))

    def world_to_pixel(self, points_world):
        return self.project(self.world_to_camera(points_world))

    def depth_image_to_points(self, depth: np.ndarray) -> np.ndarray:
        """Depth image (H, W) metres -> camera points (H, W, 3); invalid pixels give NaN."""
        d = validate_depth(depth)
        h, w = d.shape
        vv, uu = np.mgrid[0:h, 0:w]
        return self.deproject(uu, vv, d)
