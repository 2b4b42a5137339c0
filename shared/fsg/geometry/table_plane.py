"""The table plane in the camera frame: n . p + d = 0 with |n| = 1, oriented so the camera origin
is on the positive side (d > 0); a point's height above the table is n . p + d (metres). A robust
fit from a depth image, and the table depth and measured height at a pixel."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .pinhole import CameraIntrinsics, PinholeCamera
from .validation import GeometryError, validate_depth


@dataclass(frozen=True)
class TablePlane:
    """Plane n . p + d = 0 in the camera frame; n unit, camera origin on the positive side (d > 0).

    inlier_fraction: share of valid pixels within the fit tolerance (0..1, 1.0 when given).
    """

    normal: tuple[float, float, float]
    d: float
    inlier_fraction: float = 1.0

    def __post_init__(self):
        n = np.asarray(self.normal, dtype=np.float64)
        if n.shape != (3,) or not np.all(np.isfinite(n)) or not math.isfinite(self.d):
            raise GeometryError("table plane needs a finite normal (3) and offset")
        norm = np.linalg.norm(n)
        if norm < 1e-9:
            raise GeometryError("table plane normal must be non-zero")
        n, d = n / norm, self.d / norm
        if d < 0:
            n, d = -n, -d
        object.__setattr__(self, "normal", tuple(float(x) for x in n))
        object.__setattr__(self, "d", float(d))

    @classmethod
    def from_coefficients(cls, abcd) -> TablePlane:
        a = np.asarray(abcd, dtype=np.float64)
        if a.shape != (4,):
            raise GeometryError(f"table plane needs 4 coefficients (a, b, c, d), got {a.shape}")
        return cls(tuple(a[:3]), float(a[3]))

    @property
    def coefficients(self) -> tuple[float, float, float, float]:
        return (*self.normal, self.d)

    def height_of(self, points_camera) -> np.ndarray:
        """Signed height (metres) of camera-frame points above the plane (towards the camera)."""
        return np.asarray(points_camera, float) @ np.asarray(self.normal) + self.d

    def depth_at(self, camera: PinholeCamera | CameraIntrinsics, u, v) -> np.ndarray:
        """Depth (metres along the optical axis) of the plane seen through pixel (u, v)."""
        k = camera.intrinsics if isinstance(camera, PinholeCamera) else camera
        ray = np.stack(np.broadcast_arrays((np.asarray(u, float) - k.cx) / k.fx,
                                           (np.asarray(v, float) - k.cy) / k.fy,
                                           np.ones_like(np.asarray(u, float))), axis=-1)
        denom = ray @ np.asarray(self.normal)
        with np.errstate(divide="ignore", invalid="ignore"):
            z = -self.d / denom
        return np.where(denom < 0, z, np.nan)

    def to_world(self, camera: PinholeCamera) -> TablePlane:
        """The same plane expressed in the world frame (as a plane with the same sign convention)."""
        R, t = camera.T_world_camera[:3, :3], camera.T_world_camera[:3, 3]
        n_w = R @ np.asarray(self.normal)
        d_w = self.d - float(n_w @ t)
        return TablePlane(tuple(n_w), d_w, self.inlier_fraction)


def fit_table_plane(depth, intrinsics: CameraIntrinsics, *, threshold: float = 0.004,
                    iterations: int = 200, max_points: int = 20000, seed: int = 0,
                    min_valid_fraction: float = 0.05) -> TablePlane:
    """Robust RANSAC plane fit of the dominant plane in a depth image (metres).

    Invalid pixels (0 / NaN) are ignored; objects on the table are outliers. The model with most
    inliers within `threshold` metres is refined by least squares on its inliers. Deterministic for
    a seed. Raises GeometryError when too few valid pixels remain.
    """
    d = validate_depth(depth)
    valid = np.isfinite(d)
    n_valid = int(valid.sum())
    if n_valid < max(3, int(min_valid_fraction * d.size)):
        raise GeometryError(f"depth has too few valid pixels for a plane fit ({n_valid} of {d.size})")
    cam = PinholeCamera(intrinsics)
    vv, uu = np.nonzero(valid)
    rng = np.random.default_rng(seed)
    if len(vv) > max_points:
        sel = rng.choice(len(vv), max_points, replace=False)
        vv, uu = vv[sel], uu[sel]
    pts = cam.deproject(uu, vv, d[vv, uu])
    # All hypotheses at once: (iterations, 3) normals against (3, N) points.
    tri = pts[rng.integers(0, len(pts), size=(iterations, 3))]
    normals = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    norms = np.linalg.norm(normals, axis=1)
    ok = norms > 1e-12
    if not ok.any():
        raise GeometryError("plane fit failed: no non-degenerate sample")
    normals = normals[ok] / norms[ok, None]
    offsets = -np.einsum("ij,ij->i", normals, tri[ok, 0])
    counts = (np.abs(normals @ pts.T + offsets[:, None]) < threshold).sum(axis=1)
    best = int(np.argmax(counts))
    best_count = int(counts[best])
    if best_count < 3:
        raise GeometryError("plane fit failed: no plane with enough inliers")
    best_inliers = np.abs(pts @ normals[best] + offsets[best]) < threshold
    # Least-squares refinement (SVD) on the inliers, twice with re-selected inliers.
    inl = best_inliers
    for _ in range(2):
        P = pts[inl]
        centroid = P.mean(axis=0)
        _, _, vt = np.linalg.svd(P - centroid, full_matrices=False)
        n = vt[-1]
        off = -float(n @ centroid)
        inl = np.abs(pts @ n + off) < threshold
    return TablePlane(tuple(n), off, float(inl.mean()))


def table_depth_at(plane: TablePlane, intrinsics: CameraIntrinsics, x: float, y: float) -> float:
    """d_t: depth (metres) of the table plane at pixel (x, y)."""
    return float(plane.depth_at(intrinsics, x, y))


def measured_height(depth, intrinsics: CameraIntrinsics, plane: TablePlane, x: float, y: float) -> float:
    """h_m: height (metres) above the table of the depth reading at pixel (x, y); NaN if invalid.

    With a camera looking straight down this is d_t - I_d(x, y) (fsg.primitives' docstring).
    """
    d = np.asarray(depth)
    xi, yi = int(round(x)), int(round(y))
    if not (0 <= yi < d.shape[0] and 0 <= xi < d.shape[1]):
        raise GeometryError(f"pixel ({x}, {y}) is outside the {d.shape[1]}x{d.shape[0]} depth image")
    z = float(d[yi, xi])
    if not (math.isfinite(z) and z > 0):
        return float("nan")
    p = PinholeCamera(intrinsics).deproject(x, y, z)
    return float(plane.height_of(p))
