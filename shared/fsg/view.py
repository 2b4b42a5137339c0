"""The network's view of a frame: metric scale and a rectified table, whatever the camera.

A `NetworkView` is a virtual pinhole camera with the real camera's optical centre whose optical
axis is the table normal (pointing at the table) and whose focal length makes one view pixel
`resolution_m` metres on the table plane. It sees an S x S patch (S = the network input, 300).
Because the two cameras share their centre, the source image maps onto the view by the homography
K_v R_vs K_s^-1, exact for every point whatever its depth; a depth reading z_s (along the source
optical axis) becomes z_v = z_s / (R_sv r_v)_z along the view axis, so the table lies at the
constant view depth `camera_height_m` and a point's height above the table is
camera_height_m - z_v.

Frames: source = the uploaded image's optical frame (x right, y down, z forward, metres); view =
the same origin, z = -n (n the table normal towards the camera), x = the source x axis projected
onto the table plane, y = z x x. `R_sv` maps view to source coordinates (p_s = R_sv p_v).

`metric_view` builds the view the network is trained on (ground resolution from the model card:
fx, fy, the table plane and the camera height decide how much of the image it covers, tilt up to
the limit below is rectified); `crop_view` is the plain S x S crop of the image (R = I, the
source focal lengths), which is what a card without a ground resolution gets.
Training (`fsg.train.datasets`), evaluation and the service all call these functions, so the
network sees the same input everywhere. Answers stay in the uploaded image's pixels
(`grasp_to_source`) and in the world (`view_camera(T_world_camera)` with Eq. 3).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cached_property

import cv2
import numpy as np

from .geometry import CameraIntrinsics, PinholeCamera, PixelGrasp, TablePlane, wrap_angle

#: Ground resolution (m per view pixel on the table) of the shipped models: the 300 px view covers
#: 420 x 420 mm of table, the drop area with margins, and fits a 640 x 480 D435 image down to 0.55 m.
DEFAULT_GROUND_RESOLUTION_M = 0.0014

#: Largest angle (deg) between the source optical axis and the table normal that is rectified.
MAX_TILT_DEG = 45.0

#: The margin (px) around `NetworkView.source_bbox` that holds every source pixel a bilinear warp
#: of the view reads (the 2 x 2 neighbours of each sample, whose position OpenCV rounds to 1/32 px).
WINDOW_MARGIN = 2


class ViewError(ValueError):
    """A view that cannot be built from this image and camera; `field` names the culprit."""

    def __init__(self, message: str, field: str):
        super().__init__(message)
        self.field = field


@dataclass(frozen=True)
class NetworkView:
    """Virtual camera of the network input (see the module docstring).

    source: intrinsics of the uploaded image; R_sv: (3, 3) view -> source rotation; fx, fy, cx, cy:
    view intrinsics (view pixels); size: S; camera_height_m: distance (m) of the optical centre
    from the table plane; resolution_m: metres per view pixel on the table (None: a plain crop);
    x0, y0: the source pixel of view pixel (0, 0) for a plain crop (else the rounded source
    bounding box's corner, informative only).
    """

    source: CameraIntrinsics
    R_sv: np.ndarray
    fx: float
    fy: float
    cx: float
    cy: float
    size: int
    camera_height_m: float
    resolution_m: float | None = None
    x0: int = 0
    y0: int = 0

    @property
    def is_crop(self) -> bool:
        return self.resolution_m is None

    @property
    def intrinsics(self) -> CameraIntrinsics:
        return CameraIntrinsics(self.fx, self.fy, self.cx, self.cy, self.size, self.size, self.source.depth_scale)

    @property
    def K(self) -> np.ndarray:
        return self.intrinsics.K

    @cached_property
    def H_vs(self) -> np.ndarray:
        """Homography source pixel -> view pixel (3, 3); computed once per view (read-only)."""
        H = self.K @ self.R_sv.T @ np.linalg.inv(self.source.K)
        H.flags.writeable = False
        return H

    @cached_property
    def H_sv(self) -> np.ndarray:
        """Homography view pixel -> source pixel (3, 3): the inverse of H_vs, computed once."""
        H = np.linalg.inv(self.H_vs)
        H.flags.writeable = False
        return H

    @property
    def T_source_view(self) -> np.ndarray:
        T = np.eye(4)
        T[:3, :3] = self.R_sv
        return T

    def view_camera(self, T_world_camera: np.ndarray | None = None) -> PinholeCamera:
        """The view as a camera: view pixels and view depths to the world (p_w = T_wc R_sv p_v)."""
        T = np.eye(4) if T_world_camera is None else np.asarray(T_world_camera, float)
        return PinholeCamera(self.intrinsics, T @ self.T_source_view)

    def source_to_view(self, u, v) -> tuple[np.ndarray, np.ndarray]:
        """Source pixels -> view pixels (arrays of any shape)."""
        return _apply_h(self.H_vs, u, v)

    def view_to_source(self, u, v) -> tuple[np.ndarray, np.ndarray]:
        return _apply_h(self.H_sv, u, v)

    def source_bbox(self, margin: int = 0) -> tuple[int, int, int, int]:
        """(x0, y0, x1, y1) source pixels holding the view (exclusive end), clipped to the image."""
        s = self.size - 1
        u, v = self.view_to_source(np.array([0, s, s, 0, s / 2]), np.array([0, 0, s, s, 0]))
        k = self.source
        return (max(0, int(math.floor(u.min())) - margin), max(0, int(math.floor(v.min())) - margin),
                min(k.width, int(math.ceil(u.max())) + 1 + margin), min(k.height, int(math.ceil(v.max())) + 1 + margin))

    def depth_factor(self) -> np.ndarray:
        """(S, S) factor z_v / z_s per view pixel (1 for a plain crop)."""
        if self.is_crop:
            return np.ones((self.size, self.size), np.float32)
        # r_sz(u, v) = R20 (u - cx) / fx + R21 (v - cy) / fy + R22, its two terms taken per column and
        # per row and broadcast: each pixel gets the very float64 operations of the full-grid formula.
        i = np.arange(self.size, dtype=np.float64)
        col = self.R_sv[2, 0] * (i - self.cx) / self.fx
        row = self.R_sv[2, 1] * (i - self.cy) / self.fy
        r_sz = col[None, :] + row[:, None]
        r_sz += self.R_sv[2, 2]
        return np.divide(1.0, r_sz, out=r_sz).astype(np.float32)

    # ------------------------------------------------------------------ images
    def warp_image(self, image: np.ndarray, interpolation: int = cv2.INTER_LINEAR) -> np.ndarray:
        """A source image (H, W[, C]) seen in the view (S, S[, C]), same dtype."""
        if self.is_crop:
            return np.ascontiguousarray(image[self.y0:self.y0 + self.size, self.x0:self.x0 + self.size])
        return cv2.warpPerspective(image, self.H_vs, (self.size, self.size), flags=interpolation,
                                   borderMode=cv2.BORDER_REPLICATE)

    def warp_depth(self, depth_s: np.ndarray, box: tuple[int, int, int, int] | None = None) -> np.ndarray:
        """Source depth (H, W, metres along the source axis, 0 = invalid) -> view depth (S, S,
        metres along the view axis, 0 = invalid). Invalid pixels never blend into valid ones:
        values and validity are resampled apart and a view pixel is valid where >= half of its
        interpolation weight is.

        box = (x0, y0, x1, y1): depth_s is only that window of the source image, which must hold
        every pixel the view reads (`source_bbox(margin)` with margin >= WINDOW_MARGIN does): the
        answer is the same, bit for bit, as from the whole image, but only the window is scanned."""
        d = np.asarray(depth_s, np.float32)
        if box is not None:
            x0, y0, x1, y1 = (int(b) for b in box)
            if d.shape != (y1 - y0, x1 - x0):
                raise ValueError(f"warp_depth: a window of shape {d.shape} for box {box}")
        else:
            x0, y0, (y1, x1) = 0, 0, d.shape
        if self.is_crop:
            if not (x0 <= self.x0 and y0 <= self.y0 and self.x0 + self.size <= x1 and self.y0 + self.size <= y1):
                raise ValueError(f"warp_depth: box {box} does not hold the {self.size} px crop at ({self.x0}, {self.y0})")
            return np.ascontiguousarray(d[self.y0 - y0:self.y0 - y0 + self.size, self.x0 - x0:self.x0 - x0 + self.size])
        ok = np.isfinite(d)
        ok &= d > 0
        if box is None:
            num, den = np.where(ok, d, np.float32(0)), ok.astype(np.float32)
        else:  # zero canvases of the image's size: the warp reads their window only (the view's pixels)
            k = self.source
            num = np.zeros((k.height, k.width), np.float32)
            den = np.zeros((k.height, k.width), np.float32)
            np.copyto(num[y0:y1, x0:x1], d, where=ok)
            den[y0:y1, x0:x1] = ok
        size = (self.size, self.size)
        num = cv2.warpPerspective(num, self.H_vs, size, flags=cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT,
                                  borderValue=0)
        den = cv2.warpPerspective(den, self.H_vs, size, flags=cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT,
                                  borderValue=0)
        half = den >= 0.5
        with np.errstate(divide="ignore", invalid="ignore"):
            np.maximum(den, np.float32(1e-6), out=den)
            np.divide(num, den, out=num)
        num[~half] = 0
        num *= self.depth_factor()
        return num

    def table_height_map(self, plane: TablePlane, depth_v: np.ndarray) -> np.ndarray:
        """Height (m) above the table of every view pixel's point at view depth depth_v (S, S)."""
        vv, uu = np.mgrid[0:self.size, 0:self.size].astype(np.float64)
        p_v = np.stack([(uu - self.cx) / self.fx * depth_v, (vv - self.cy) / self.fy * depth_v, depth_v], -1)
        return plane.height_of(p_v @ self.R_sv.T).astype(np.float32)

    # ------------------------------------------------------------------ grasps
    def grasp_to_source(self, g: PixelGrasp, z_v: float) -> PixelGrasp:
        """A grasp in view pixels at view depth z_v (m) -> the same grasp in source pixels."""
        if self.is_crop:
            return PixelGrasp(g.x + self.x0, g.y + self.y0, g.angle, g.width, g.quality, g.length)
        d = np.array([math.cos(g.angle), -math.sin(g.angle)])
        e = np.array([math.sin(g.angle), math.cos(g.angle)])
        half, jaw = g.width / 2.0, g.jaw_length / 2.0
        pts = np.array([[g.x, g.y], [g.x - d[0] * half, g.y - d[1] * half], [g.x + d[0] * half, g.y + d[1] * half],
                        [g.x - e[0] * jaw, g.y - e[1] * jaw], [g.x + e[0] * jaw, g.y + e[1] * jaw]])
        u, v = self.view_to_source(pts[:, 0], pts[:, 1])  # one plane z_v: the homography is exact
        dx, dy = u[2] - u[1], v[2] - v[1]
        length = float(math.hypot(u[4] - u[3], v[4] - v[3]))
        return PixelGrasp(float(u[0]), float(v[0]), wrap_angle(math.atan2(-dy, dx)), float(math.hypot(dx, dy)),
                          g.quality, length if length > 0 else None)

    def rects_to_view(self, rects_source: np.ndarray) -> np.ndarray:
        """Grasp rectangle corners (N, 4, 2) in source pixels -> view pixels (float64)."""
        r = np.asarray(rects_source, np.float64)
        if self.is_crop:
            return r - np.array([self.x0, self.y0])
        u, v = self.source_to_view(r[..., 0], r[..., 1])
        return np.stack([u, v], -1)

    def rects_to_source(self, rects_view: np.ndarray) -> np.ndarray:
        r = np.asarray(rects_view, np.float64)
        if self.is_crop:
            return r + np.array([self.x0, self.y0])
        u, v = self.view_to_source(r[..., 0], r[..., 1])
        return np.stack([u, v], -1)


def _apply_h(H: np.ndarray, u, v) -> tuple[np.ndarray, np.ndarray]:
    u, v = np.broadcast_arrays(np.asarray(u, np.float64), np.asarray(v, np.float64))
    w = H[2, 0] * u + H[2, 1] * v + H[2, 2]
    return (H[0, 0] * u + H[0, 1] * v + H[0, 2]) / w, (H[1, 0] * u + H[1, 1] * v + H[1, 2]) / w


def crop_view(intrinsics: CameraIntrinsics, x0: int, y0: int, size: int, plane: TablePlane | None = None) -> NetworkView:
    """The plain size x size crop at (x0, y0) of the source image as a view (no resampling)."""
    k = intrinsics
    if x0 < 0 or y0 < 0 or x0 + size > k.width or y0 + size > k.height:
        raise ViewError(f"ROI x0={x0}, y0={y0}, size={size} is outside the {k.width}x{k.height} image", "roi")
    h = float(plane.d) if plane is not None else float("nan")
    return NetworkView(k, np.eye(3), k.fx, k.fy, k.cx - x0, k.cy - y0, size, h, None, int(x0), int(y0))


def metric_view(intrinsics: CameraIntrinsics, plane: TablePlane, centre_px: tuple[float, float],
                resolution_m: float, size: int, margin_px: float = 0.5) -> NetworkView:
    """The rectified view of `size` px at `resolution_m` m/px on the table, centred on the table
    point seen through source pixel `centre_px`. Raises ViewError (field "camera.table_plane" or
    "roi") when the table is behind the camera, too oblique, or the view needs more than the image.
    """
    if not (math.isfinite(resolution_m) and resolution_m > 0):
        raise ValueError(f"resolution_m must be > 0, got {resolution_m}")
    k = intrinsics
    n = np.asarray(plane.normal, np.float64)
    e_z = -n  # towards the table
    H = float(plane.d)
    if not (H > 0) or e_z[2] <= math.cos(math.radians(MAX_TILT_DEG)):
        tilt = math.degrees(math.acos(float(np.clip(e_z[2], -1, 1))))
        raise ViewError(f"camera.table_plane: the table plane is {tilt:.0f} deg off the optical axis (at most {MAX_TILT_DEG:.0f} deg: "
                        "the table must lie in front of the camera, roughly facing it)", "camera.table_plane")
    e_x = np.array([1.0, 0.0, 0.0]) - e_z[0] * e_z
    e_x /= np.linalg.norm(e_x)
    e_y = np.cross(e_z, e_x)
    R_sv = np.stack([e_x, e_y, e_z], axis=1)
    f = H / float(resolution_m)
    r_s = np.array([(centre_px[0] - k.cx) / k.fx, (centre_px[1] - k.cy) / k.fy, 1.0])
    r_v = R_sv.T @ r_s
    if r_v[2] <= 1e-6:
        raise ViewError("camera.table_plane: the ROI centre does not look at the table plane", "camera.table_plane")
    c = (size - 1) / 2.0
    cx, cy = c - f * r_v[0] / r_v[2], c - f * r_v[1] / r_v[2]
    s = size - 1
    corners = np.array([[0, 0], [s, 0], [s, s], [0, s]], np.float64)
    rays = np.stack([(corners[:, 0] - cx) / f, (corners[:, 1] - cy) / f, np.ones(4)], -1) @ R_sv.T
    if np.any(rays[:, 2] <= 1e-6):
        raise ViewError("camera.table_plane: the network view reaches behind the camera (tilt too large)",
                        "camera.table_plane")
    u = k.fx * rays[:, 0] / rays[:, 2] + k.cx
    v = k.fy * rays[:, 1] / rays[:, 2] + k.cy
    lo, hi_u, hi_v = -margin_px, k.width - 1 + margin_px, k.height - 1 + margin_px
    if u.min() < lo or v.min() < lo or u.max() > hi_u or v.max() > hi_v:
        side_m = size * resolution_m
        raise ViewError(
            f"roi: the network view ({side_m * 1000:.0f} x {side_m * 1000:.0f} mm of table at {resolution_m * 1000:.2f} mm/px, "
            f"camera {H:.2f} m from the table) needs source pixels x {u.min():.0f}..{u.max():.0f}, "
            f"y {v.min():.0f}..{v.max():.0f}, outside the {k.width}x{k.height} image: move the ROI, raise the "
            "camera or use a wider lens", "roi")
    x0, y0 = int(math.floor(u.min())), int(math.floor(v.min()))
    return NetworkView(k, R_sv, f, f, cx, cy, size, H, float(resolution_m), max(0, x0), max(0, y0))


def network_view(intrinsics: CameraIntrinsics, plane: TablePlane, size: int, resolution_m: float | None,
                 centre_px: tuple[float, float] | None = None, roi_xy: tuple[int, int] | None = None,
                 margin_px: float = 6.0) -> NetworkView:
    """The view a model card asks for: `metric_view` when it states a ground resolution, else the
    plain crop. The view is centred on source pixel centre_px, or on the centre of the size x size
    ROI whose top-left corner is roi_xy, or on the image centre. margin_px: how far (px) the view
    may reach past the image border, filled from the replicated border (colour) and by inpainting
    (depth): a plane-fit error moves a view that just fits by a pixel or two."""
    k = intrinsics
    if centre_px is None:
        if roi_xy is not None:
            centre_px = (roi_xy[0] + (size - 1) / 2.0, roi_xy[1] + (size - 1) / 2.0)
        else:
            centre_px = ((k.width - 1) / 2.0, (k.height - 1) / 2.0)
    if resolution_m is None:
        if roi_xy is None:
            roi_xy = (int(round(centre_px[0] - (size - 1) / 2.0)), int(round(centre_px[1] - (size - 1) / 2.0)))
            if k.width < size or k.height < size:
                raise ViewError(f"image {k.width}x{k.height} is smaller than the {size}x{size} network input", "rgb")
            roi_xy = (int(np.clip(roi_xy[0], 0, k.width - size)), int(np.clip(roi_xy[1], 0, k.height - size)))
        return crop_view(k, roi_xy[0], roi_xy[1], size, plane)
    return metric_view(k, plane, centre_px, resolution_m, size, margin_px)


def card_resolution(input_spec: dict | None) -> float | None:
    """Ground resolution (m/px) a model card's "input" section asks for (None: a plain crop)."""
    r = (input_spec or {}).get("ground_resolution_m")
    return None if r is None else float(r)
