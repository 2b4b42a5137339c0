"""Grasp geometry: grasps in pixels (paper Eq. 2) and in the world (Eq. 1), grasp rectangles,
the Cornell / GG-CNN success match, the pinhole camera, the pixel -> world transform (Eq. 3)
and a robust table-plane fit.

Conventions (README "Conventions"):
- Pixel frame: x right, y down, origin top-left of the full image. A grasp angle theta is the
  direction of the closing line (through both fingertips), radians in (-pi/2, pi/2], measured
  from the image x axis counter-clockwise *as the image is viewed*: the unit vector of the
  closing line in pixel coordinates is (cos theta, -sin theta).
- Camera frame: OpenCV optical frame (x right, y down, z forward), metres.
- World frame: z up, metres; the table plane is z = 0 unless a plane is given.
- Table plane (camera frame): n . p + d = 0 with |n| = 1, oriented so the camera origin is on
  the positive side (d > 0); the height of a point p above the table is n . p + d.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

HALF_PI = math.pi / 2.0


class GeometryError(ValueError):
    """Invalid geometric input (non-finite intrinsics, non-rigid transform, empty image...)."""


# ----------------------------------------------------------------------------- angles

def wrap_angle(theta):
    """Wrap an angle (radians, scalar or array) of an undirected line to (-pi/2, pi/2]."""
    t = np.asarray(theta, dtype=np.float64)
    w = -(np.mod(-t + HALF_PI, math.pi) - HALF_PI)  # maps to (-pi/2, pi/2]
    if np.ndim(w) == 0:
        return float(w)
    return w


def angle_difference(a, b):
    """Smallest absolute difference of two line angles, compared modulo pi, in [0, pi/2]."""
    d = np.abs(np.mod(np.asarray(a, float) - np.asarray(b, float), math.pi))
    d = np.minimum(d, math.pi - d)
    return float(d) if np.ndim(d) == 0 else d


# ----------------------------------------------------------------------------- grasps

@dataclass(frozen=True)
class PixelGrasp:
    """Paper Eq. (2): g_p = (x_p, y_p, theta_p, w_p, q) in the full image.

    x, y: centre in pixels; angle: radians in (-pi/2, pi/2] (see module docstring); width: finger
    opening in pixels (> 0); quality: 0..1; length: jaw size along the finger in pixels (used only
    to draw / match rectangles; defaults to width / 2 as GG-CNN does).
    """

    x: float
    y: float
    angle: float
    width: float
    quality: float = 1.0
    length: float | None = None

    def __post_init__(self):
        for name in ("x", "y", "angle", "width", "quality"):
            if not math.isfinite(getattr(self, name)):
                raise GeometryError(f"PixelGrasp.{name} must be finite, got {getattr(self, name)!r}")
        if self.width <= 0:
            raise GeometryError(f"PixelGrasp.width must be > 0 px, got {self.width}")
        object.__setattr__(self, "angle", wrap_angle(self.angle))
        if self.length is not None and not (math.isfinite(self.length) and self.length > 0):
            raise GeometryError(f"PixelGrasp.length must be > 0 px, got {self.length}")

    @property
    def jaw_length(self) -> float:
        return self.length if self.length is not None else self.width / 2.0

    def to_rectangle(self) -> GraspRectangle:
        return GraspRectangle.from_grasp(self.x, self.y, self.angle, self.width, self.jaw_length)


@dataclass(frozen=True)
class WorldGrasp:
    """Paper Eq. (1): g_w = (x_w, y_w, z_w, theta_w, w_w, q) in the world frame.

    x, y, z: gripper centre in metres (z up); yaw: rotation about world z of the closing line,
    radians in (-pi/2, pi/2]; width: opening in metres; quality: 0..1.
    """

    x: float
    y: float
    z: float
    yaw: float
    width: float
    quality: float = 1.0

    def __post_init__(self):
        for name in ("x", "y", "z", "yaw", "width", "quality"):
            if not math.isfinite(getattr(self, name)):
                raise GeometryError(f"WorldGrasp.{name} must be finite, got {getattr(self, name)!r}")
        if self.width <= 0:
            raise GeometryError(f"WorldGrasp.width must be > 0 m, got {self.width}")
        object.__setattr__(self, "yaw", wrap_angle(self.yaw))


# ----------------------------------------------------------------------------- rectangles

@dataclass(frozen=True)
class GraspRectangle:
    """A grasp rectangle (Cornell convention): 4 corners (x, y) in pixels, in order.

    Corners 0->1 run along the closing line (the opening width), 1->2 along the jaw (length).
    """

    points: np.ndarray = field(repr=False)

    def __post_init__(self):
        pts = np.asarray(self.points, dtype=np.float64)
        if pts.shape != (4, 2) or not np.all(np.isfinite(pts)):
            raise GeometryError(f"a grasp rectangle needs 4 finite (x, y) corners, got shape {pts.shape}")
        object.__setattr__(self, "points", pts)

    @classmethod
    def from_grasp(cls, x: float, y: float, angle: float, width: float, length: float) -> GraspRectangle:
        if width <= 0 or length <= 0:
            raise GeometryError(f"rectangle width and length must be > 0, got {width}, {length}")
        u = np.array([math.cos(angle), -math.sin(angle)])  # closing direction (pixel frame)
        v = np.array([math.sin(angle), math.cos(angle)])  # jaw direction, perpendicular
        c = np.array([x, y], dtype=np.float64)
        hw, hl = width / 2.0, length / 2.0
        pts = np.stack([c - u * hw - v * hl, c + u * hw - v * hl, c + u * hw + v * hl, c - u * hw + v * hl])
        return cls(pts)

    @property
    def center(self) -> tuple[float, float]:
        c = self.points.mean(axis=0)
        return float(c[0]), float(c[1])

    @property
    def angle(self) -> float:
        dx, dy = self.points[1] - self.points[0]
        return wrap_angle(math.atan2(-dy, dx))

    @property
    def width(self) -> float:
        return float(np.linalg.norm(self.points[1] - self.points[0]))

    @property
    def length(self) -> float:
        return float(np.linalg.norm(self.points[2] - self.points[1]))

    def to_grasp(self, quality: float = 1.0) -> PixelGrasp:
        x, y = self.center
        return PixelGrasp(x, y, self.angle, self.width, quality, self.length)

    def area(self) -> float:
        return abs(_polygon_area(self.points))

    def iou(self, other: GraspRectangle) -> float:
        return rectangle_iou(self, other)


def _polygon_area(p: np.ndarray) -> float:
    x, y = p[:, 0], p[:, 1]
    return 0.5 * float(np.dot(x, np.roll(y, -1)) - np.dot(y, np.roll(x, -1)))


def _ccw(p: np.ndarray) -> np.ndarray:
    return p if _polygon_area(p) >= 0 else p[::-1]


def _clip_convex(subject: np.ndarray, clip: np.ndarray) -> np.ndarray:
    """Sutherland-Hodgman clipping of a convex polygon by a counter-clockwise convex polygon."""
    out = list(subject)
    n = len(clip)
    for i in range(n):
        a, b = clip[i], clip[(i + 1) % n]
        edge = b - a
        inp, out = out, []
        if not inp:
            break

        def side(p, a=a, edge=edge):
            return edge[0] * (p[1] - a[1]) - edge[1] * (p[0] - a[0])

        for j in range(len(inp)):
            cur, prev = inp[j], inp[j - 1]
            sc, sp = side(cur), side(prev)
            if sc >= 0:
                if sp < 0:
                    out.append(prev + (cur - prev) * (sp / (sp - sc)))
                out.append(cur)
            elif sp >= 0:
                out.append(prev + (cur - prev) * (sp / (sp - sc)))
    return np.array(out) if out else np.zeros((0, 2))


def rectangle_iou(a: GraspRectangle, b: GraspRectangle) -> float:
    """Intersection over union of two (convex) grasp rectangles, 0..1."""
    pa, pb = _ccw(a.points), _ccw(b.points)
    inter_poly = _clip_convex(pa, pb)
    inter = abs(_polygon_area(inter_poly)) if len(inter_poly) >= 3 else 0.0
    union = a.area() + b.area() - inter
    return float(inter / union) if union > 0 else 0.0


def grasp_match(pred: GraspRectangle | PixelGrasp, truth: GraspRectangle | PixelGrasp,
                iou_threshold: float = 0.25, angle_threshold: float = math.radians(30.0)) -> bool:
    """Cornell / GG-CNN success: IoU > 0.25 and angle difference <= 30 deg (modulo pi)."""
    ra = pred.to_rectangle() if isinstance(pred, PixelGrasp) else pred
    rb = truth.to_rectangle() if isinstance(truth, PixelGrasp) else truth
    if angle_difference(ra.angle, rb.angle) > angle_threshold + 1e-12:
        return False
    return rectangle_iou(ra, rb) > iou_threshold


def any_match(pred, truths, **kw) -> bool:
    """True when `pred` matches at least one of the ground-truth rectangles."""
    return any(grasp_match(pred, t, **kw) for t in truths)


# ----------------------------------------------------------------------------- camera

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


def width_px_to_m(width_px, depth_m, focal_px):
    """Opening width in pixels -> metres at a given depth (metres) and focal length (pixels)."""
    if np.any(np.asarray(focal_px) <= 0):
        raise GeometryError("focal length must be > 0")
    return np.asarray(width_px) * np.asarray(depth_m) / np.asarray(focal_px)


def width_m_to_px(width_m, depth_m, focal_px):
    """Opening width in metres -> pixels at a given depth (metres) and focal length (pixels)."""
    if np.any(np.asarray(depth_m) <= 0):
        raise GeometryError("depth must be > 0 to convert a width to pixels")
    return np.asarray(width_m) * np.asarray(focal_px) / np.asarray(depth_m)


def pixel_grasp_to_world(grasp: PixelGrasp, z: float, camera: PinholeCamera) -> WorldGrasp:
    """Paper Eq. (3): g_w = T_p^w(g_p, z), with z the depth (metres) at the grasp centre.

    The centre is deprojected at depth z and moved to the world; the yaw is the world angle of
    the closing line (both fingertips deprojected at depth z); the width is scaled by z / f
    (the mean focal length along the closing direction).
    """
    if not (math.isfinite(z) and z > 0):
        raise GeometryError(f"grasp depth z must be finite and > 0 m, got {z}")
    k = camera.intrinsics
    u = np.array([math.cos(grasp.angle), -math.sin(grasp.angle)])
    half = grasp.width / 2.0
    ends_px = np.array([[grasp.x, grasp.y], [grasp.x, grasp.y]]) + np.array([-u * half, u * half])
    centre_w = camera.pixel_to_world(grasp.x, grasp.y, z)
    ends_w = camera.pixel_to_world(ends_px[:, 0], ends_px[:, 1], np.array([z, z]))
    d = ends_w[1] - ends_w[0]
    yaw = wrap_angle(math.atan2(d[1], d[0]))
    f_along = math.hypot(k.fx * u[0], k.fy * u[1]) / math.hypot(u[0], u[1])
    # Width measured along the closing line in the camera frame, robust to anisotropic pixels.
    width_m = float(grasp.width * z / f_along) if f_along > 0 else float(np.linalg.norm(d))
    return WorldGrasp(float(centre_w[0]), float(centre_w[1]), float(centre_w[2]), yaw, width_m, grasp.quality)


def world_grasp_to_pixel(grasp: WorldGrasp, camera: PinholeCamera) -> PixelGrasp:
    """Inverse of Eq. (3) for a camera looking roughly down: project centre and fingertips."""
    c = np.array([grasp.x, grasp.y, grasp.z])
    d = np.array([math.cos(grasp.yaw), math.sin(grasp.yaw), 0.0]) * grasp.width / 2.0
    u, v, _ = camera.world_to_pixel(np.stack([c, c - d, c + d]))
    dx, dy = u[2] - u[1], v[2] - v[1]
    return PixelGrasp(float(u[0]), float(v[0]), math.atan2(-dy, dx), float(math.hypot(dx, dy)), grasp.quality)


# ----------------------------------------------------------------------------- depth + table

def validate_depth(depth, name: str = "depth") -> np.ndarray:
    """Return a float64 (H, W) depth in metres with invalid pixels (<= 0, NaN, inf) as NaN."""
    d = np.asarray(depth)
    if d.ndim != 2 or d.size == 0 or min(d.shape) == 0:
        raise GeometryError(f"{name} must be a non-empty 2-D image, got shape {d.shape}")
    d = d.astype(np.float64, copy=True)
    d[~np.isfinite(d) | (d <= 0)] = np.nan
    return d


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
