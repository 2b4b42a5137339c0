"""Geometric grasp labels from the TRUE height map (before any sensor artefact).

For every visible object and every closing angle theta (geometry.py convention: radians in
(-pi/2, pi/2], closing direction (cos theta, -sin theta) in pixels), the object's mask is
resampled on a grid aligned with the closing line (X along it, Y along the jaw). A candidate
grasp at jaw offset Y is kept when

- width: the object's outermost extent over the jaw band (Y +- jaw/2), plus a finger margin on
  each side, fits the hand's opening (`max_open_m`, converted to pixels at the object's depth);
- antipodal: the silhouette's slope at both contacts lies within the friction cone
  (`cone_deg`), i.e. the contact normals are nearly along the closing line;
- clearance: no pixel of another object higher than 4 mm inside the rectangle or under the
  finger footprints (soft fingertips slide over a sheet or card), and the whole rectangle inside
  the image.

Each label carries the Cornell rectangle (4 corners, full 640 x 480 image; corners 0->1 along the
closing line, 1->2 along the jaw), the opening width (px), the jaw size (px), and the object's
true height (m above the table) at the grasp: the highest point of the object between the
fingers (what the hand must clear: fsg.primitives' primitive 2 uses the object's top at the grasp).
`label_to_world` maps a label to a `WorldGrasp` (Eq. 3 with the true depth of that top) so the
executor can validate labels physically with its soft gripper.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np

from ..geometry import GraspRectangle, PinholeCamera, PixelGrasp, WorldGrasp, pixel_grasp_to_world


@dataclass(frozen=True)
class LabelConfig:
    """Hand and sampling parameters (metres, degrees, pixels)."""

    max_open_m: float = 0.095  # widest usable opening of the soft hand (max ~0.10 m)
    finger_margin_m: float = 0.008  # free space left on each side of the object when open
    finger_thickness_m: float = 0.012  # footprint of a fingertip along the closing line
    jaw_m: float = 0.020  # finger (jaw) size along the jaw direction = rectangle length
    cone_deg: float = 30.0  # friction cone half angle of the soft fingertips
    n_angles: int = 18  # closing angles in 10 deg steps
    row_stride_px: int = 2  # jaw offsets sampled every N px
    max_per_object: int = 64  # labels kept per object (spread evenly over the candidates)
    min_object_pixels: int = 12  # smaller (almost hidden) objects get no labels
    obstacle_min_height_m: float = 0.004  # lower parts of other objects do not block the fingers


@dataclass
class GraspLabels:
    """Labels of one scene. rects (N, 4, 2) float32 px corners; angles, widths_px, jaw_px (N,);
    centres (N, 2) px; heights_m (N,) true object height at each grasp; body_ids (N,) int32."""

    rects: np.ndarray
    centres: np.ndarray
    angles: np.ndarray
    widths_px: np.ndarray
    jaw_px: np.ndarray
    heights_m: np.ndarray
    body_ids: np.ndarray

    def __len__(self) -> int:
        return int(len(self.rects))

    def grasp(self, i: int) -> PixelGrasp:
        return PixelGrasp(float(self.centres[i, 0]), float(self.centres[i, 1]), float(self.angles[i]),
                          float(self.widths_px[i]), 1.0, float(self.jaw_px[i]))

    def rectangle(self, i: int) -> GraspRectangle:
        return GraspRectangle(self.rects[i])

    @classmethod
    def empty(cls) -> GraspLabels:
        z = np.zeros((0,), np.float32)
        return cls(np.zeros((0, 4, 2), np.float32), np.zeros((0, 2), np.float32), z, z, z, z,
                   np.zeros((0,), np.int32))


def _window_reduce(a: np.ndarray, half: int, fn) -> np.ndarray:
    """Sliding min/max over rows (axis 0) with a window of 2*half+1, edge-padded."""
    if half <= 0:
        return a
    pad_val = np.nan
    p = np.concatenate([np.full((half,) + a.shape[1:], pad_val), a, np.full((half,) + a.shape[1:], pad_val)])
    w = np.lib.stride_tricks.sliding_window_view(p, 2 * half + 1, axis=0)
    import warnings

    with np.errstate(all="ignore"), warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        return fn(w, axis=-1)


@dataclass(frozen=True)
class _HandPx:
    """The hand at the object's depth, in pixels: widest opening, free margin each side, fingertip
    footprint along the closing line, jaw size and half of it (rows of the jaw band)."""

    max_open: float
    margin: float
    fthick: float
    jaw: float
    half_jaw: int


def _hand_px(cfg: LabelConfig, k, z_obj: float) -> _HandPx:
    """The hand of `cfg` (metres) seen at depth z_obj (m) through intrinsics k (mean focal length)."""
    f = 0.5 * (k.fx + k.fy)
    px_per_m = f / z_obj
    jaw = max(3.0, cfg.jaw_m * px_per_m)
    return _HandPx(cfg.max_open_m * px_per_m, cfg.finger_margin_m * px_per_m, cfg.finger_thickness_m * px_per_m,
                   jaw, max(1, int(round(jaw / 2))))


def object_grasps(body_id: int, seg: np.ndarray, height: np.ndarray, depth: np.ndarray,
                  camera: PinholeCamera, cfg: LabelConfig | None = None) -> GraspLabels:
    """Labels of one object; height: true height map (m); depth: true depth (m)."""
    cfg = cfg or LabelConfig()
    mask = seg == body_id
    if int(mask.sum()) < cfg.min_object_pixels:
        return GraspLabels.empty()
    ys, xs = np.nonzero(mask)
    hand = _hand_px(cfg, camera.intrinsics, float(np.median(depth[ys, xs])))
    centre = float(xs.mean()), float(ys.mean())
    extent = float(np.hypot(xs.max() - xs.min(), ys.max() - ys.min()))
    R = int(math.ceil(extent / 2 + hand.margin + hand.fthick + hand.jaw + 4))
    grid = np.arange(-R, R + 1, dtype=np.float32)
    XY = np.meshgrid(grid, grid)  # rows: jaw offset Y, columns: position X along the closing line
    # obstacles: other objects standing higher than `obstacle_min_height_m` (soft fingertips slide
    # over a sheet or a card lying under the object)
    other = (seg >= 0) & ~mask & (height > cfg.obstacle_min_height_m)
    found = []
    for ai in range(cfg.n_angles):
        theta = -math.pi / 2 + math.pi * (ai + 1) / cfg.n_angles  # (-pi/2, pi/2]
        found += _grasps_at_angle(theta, centre, grid, XY, mask, other, height, hand, cfg, seg.shape)
    return _labels(found, hand.jaw, body_id, cfg)


def _grasps_at_angle(theta: float, centre, grid: np.ndarray, XY, mask: np.ndarray, other: np.ndarray,
                     height: np.ndarray, hand: _HandPx, cfg: LabelConfig, shape) -> list[tuple]:
    """The kept grasps of closing angle theta (rad): (rect (4, 2) px, centre (x, y) px, theta,
    width px, height m), one per sampled jaw offset that passes width, antipodal, clearance and
    image checks."""
    u, v, m, ob, hm = _resample(theta, centre, XY, mask, other, height)
    has, lo, hi, hmax, width, anti = _jaw_band_profile(m, hm, hand, cfg)
    rows = np.arange(0, len(grid), max(1, cfg.row_stride_px))
    ok = has[rows] & anti[rows] & np.isfinite(width[rows]) & (width[rows] <= hand.max_open)
    if not ok.any():
        return []
    H, W = shape
    cx, cy = centre
    R = (len(grid) - 1) // 2  # the grid runs -R..R px
    n = m.shape[1]
    # clearance: integral image of other objects over rectangle + finger footprints
    ii = np.pad(ob.cumsum(0).cumsum(1), ((1, 0), (1, 0)))
    found = []
    for r in rows[ok]:
        left = lo[r] - hand.margin - hand.fthick
        right = hi[r] + hand.margin + hand.fthick
        c0, c1 = int(max(0, math.floor(left))), int(min(n, math.ceil(right) + 1))
        r0, r1 = max(0, r - hand.half_jaw), min(len(grid), r + hand.half_jaw + 1)
        blocked = ii[r1, c1] - ii[r0, c1] - ii[r1, c0] + ii[r0, c0]
        if blocked > 0:
            continue
        xc = 0.5 * (lo[r] + hi[r]) - R
        yc = grid[r]
        px = cx + xc * u[0] + yc * v[0]
        py = cy + xc * u[1] + yc * v[1]
        w_px = float(width[r])
        hw_, hl_ = w_px / 2.0, hand.jaw / 2.0
        c_ = np.array([px, py])
        rect = np.stack([c_ - u * hw_ - v * hl_, c_ + u * hw_ - v * hl_, c_ + u * hw_ + v * hl_,
                         c_ - u * hw_ + v * hl_])  # == GraspRectangle.from_grasp(...).points
        if rect[:, 0].min() < 0 or rect[:, 1].min() < 0 or rect[:, 0].max() > W - 1 or rect[:, 1].max() > H - 1:
            continue
        found.append((rect, (px, py), theta, w_px, float(hmax[r])))
    return found


def _resample(theta: float, centre, XY, mask: np.ndarray, other: np.ndarray, height: np.ndarray):
    """The closing line's unit vectors u (closing) and v (jaw), pixel frame, and the object's mask,
    the obstacles and the height map (m, the object's only) resampled on the grid XY about the
    object's centre (x, y) px, aligned with the closing line at theta."""
    cx, cy = centre
    X, Y = XY
    u = np.array([math.cos(theta), -math.sin(theta)], np.float32)
    v = np.array([math.sin(theta), math.cos(theta)], np.float32)
    mapx = (cx + X * u[0] + Y * v[0]).astype(np.float32)
    mapy = (cy + X * u[1] + Y * v[1]).astype(np.float32)
    m = cv2.remap(mask.astype(np.uint8), mapx, mapy, cv2.INTER_NEAREST, borderValue=0).astype(bool)
    ob = cv2.remap(other.astype(np.uint8), mapx, mapy, cv2.INTER_NEAREST, borderValue=0).astype(np.float64)
    hm = cv2.remap(height.astype(np.float32), mapx, mapy, cv2.INTER_NEAREST, borderValue=0)
    hm = np.where(m, hm, 0.0)
    return u, v, m, ob, hm


def _jaw_band_profile(m: np.ndarray, hm: np.ndarray, hand: _HandPx, cfg: LabelConfig):
    """Per row (jaw offset) of the resampled mask m: whether the object is there, its outermost
    columns lo, hi over the jaw band, its highest point there (m), the opening width it needs
    (px, margins included) and whether both contacts are antipodal (silhouette slope within the
    friction cone, smoothed over 2 rows)."""
    has = m.any(axis=1)
    n = m.shape[1]
    first = np.where(has, m.argmax(axis=1), np.nan).astype(np.float64)
    last = np.where(has, n - 1 - m[:, ::-1].argmax(axis=1), np.nan).astype(np.float64)
    lo = _window_reduce(first, hand.half_jaw, np.nanmin)
    hi = _window_reduce(last, hand.half_jaw, np.nanmax)
    hmax = _window_reduce(hm.max(axis=1).astype(np.float64), hand.half_jaw, np.nanmax)
    width = (hi - lo + 1) + 2 * hand.margin
    sl = np.abs(np.gradient(np.nan_to_num(first, nan=1e6), axis=0))
    sr = np.abs(np.gradient(np.nan_to_num(last, nan=1e6), axis=0))
    tan_c = math.tan(math.radians(cfg.cone_deg))
    anti = (sl <= tan_c * 1.0 + 0.5) & (sr <= tan_c * 1.0 + 0.5)
    return has, lo, hi, hmax, width, anti


def _labels(found: list[tuple], jaw: float, body_id: int, cfg: LabelConfig) -> GraspLabels:
    """The GraspLabels of one object's kept grasps, at most `max_per_object` spread evenly."""
    nlab = len(found)
    if nlab == 0:
        return GraspLabels.empty()
    idx = np.arange(nlab)
    if nlab > cfg.max_per_object:
        idx = np.unique(np.round(np.linspace(0, nlab - 1, cfg.max_per_object)).astype(int))
    rects, centres, angles, widths, heights = (list(c) for c in zip(*found))
    return GraspLabels(
        rects=np.asarray(rects, np.float32)[idx],
        centres=np.asarray(centres, np.float32)[idx],
        angles=_angles_f32(np.asarray(angles))[idx],
        widths_px=np.asarray(widths, np.float32)[idx],
        jaw_px=np.full(len(idx), jaw, np.float32),
        heights_m=np.asarray(heights, np.float32)[idx],
        body_ids=np.full(len(idx), body_id, np.int32),
    )


_HALF_PI_F32 = np.nextafter(np.float32(math.pi / 2), np.float32(0))  # largest float32 <= pi/2


def _angles_f32(a: np.ndarray) -> np.ndarray:
    """float32 angles that stay in (-pi/2, pi/2] (float32(pi/2) itself is slightly above pi/2)."""
    return np.minimum(a.astype(np.float32), _HALF_PI_F32)


def concat_labels(parts: list[GraspLabels]) -> GraspLabels:
    parts = [p for p in parts if len(p)]
    if not parts:
        return GraspLabels.empty()
    return GraspLabels(*(np.concatenate([getattr(p, f) for p in parts]) for f in
                         ("rects", "centres", "angles", "widths_px", "jaw_px", "heights_m", "body_ids")))


_TD_CACHE: dict = {}


def table_depth_image(plane, intrinsics) -> np.ndarray:
    """Depth (m, float32 (H, W)) of the table plane at every pixel (cached per plane)."""
    key = (plane.coefficients, intrinsics)
    if key not in _TD_CACHE:
        vv, uu = np.mgrid[0:intrinsics.height, 0:intrinsics.width]
        if len(_TD_CACHE) > 8:
            _TD_CACHE.clear()
        _TD_CACHE[key] = plane.depth_at(intrinsics, uu, vv).astype(np.float32)
    return _TD_CACHE[key]


def scene_grasps(frame, cfg: LabelConfig | None = None) -> GraspLabels:
    """Labels of every visible object of a `SimFrame` (true geometry: depth_ideal, seg)."""
    vv, uu = np.mgrid[0:frame.depth_ideal.shape[0], 0:frame.depth_ideal.shape[1]]
    pts = frame.camera.deproject(uu, vv, frame.depth_ideal)  # heights along the table normal: any tilt
    height = np.clip(frame.table_plane.height_of(pts), 0.0, None).astype(np.float32)
    return concat_labels([object_grasps(o.body_id, frame.seg, height, frame.depth_ideal, frame.camera, cfg)
                          for o in frame.objects])


def label_to_world(grasp: PixelGrasp, height_m: float, camera: PinholeCamera,
                   table_depth_m: float | None = None) -> WorldGrasp:
    """A label as a world grasp (Eq. 3) at the depth of the object's top at the grasp.

    The camera looks down at the table z = 0, so the depth of the top is the table depth at the
    grasp centre minus the height (exact for the layout's camera); the world z is then `height_m`.
    """
    if table_depth_m is None:
        from .world_plane import plane_world_to_camera

        table_depth_m = float(plane_world_to_camera(camera).depth_at(camera, grasp.x, grasp.y))
    return pixel_grasp_to_world(grasp, float(table_depth_m - height_m), camera)
