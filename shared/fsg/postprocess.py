"""Network maps -> ranked grasps (paper Eqs. 5-7), shared by the service and `fsg eval`.

Q is Gaussian-smoothed; the maxima are the pixels within `plateau_rel` (relative) of the largest
smoothed quality in their `maxima_window_px` neighbourhood; they are grouped by connected-component
labelling and each component gives one grasp at its geometric centre (paper Sec. III-C: "in case
of multiple maxima ... the geometry center of each connected component"); grasps are ranked by the
component's best quality and kept `min_distance` pixels apart. A quality map is a plateau over
the graspable part of an object, so its centre, not an arbitrary peak near the rim, is chosen:
on the 24 unseen test objects the median distance of the top grasp from the object's centroid
fell from 0.75 to 0.09 object radii (plateau_rel 0.3 vs a strict 1 % local-maximum rule). Angle =
0.5 * atan2(sin 2theta, cos 2theta) (fsg.geometry's angle convention), width = W * width_scale_px, height
h* = H * height_scale_m (metres above the table), each read around the grasp centre.

Opening limit (`max_opening_m`, card postprocess; None: off): the labels teach openings up to the
soft hand's widest usable one (fsg.sim.labels.LabelConfig.max_open_m, 95 mm at the object's
depth), so a wider width is the network's extrapolation, not a grasp the hand was taught. On a
metric view (fsg.view) `limit_openings` caps each grasp's width at that opening, converted to view
pixels at the grasp's top (ground resolution, magnified by d / (d - h) for a top h above a table
d away). Session 17: FSG answered the held-out cups 1.22x the labelled opening (median; RGB-D
GG-CNN2 0.98x), up to 129 mm.

Avoided points (`AvoidZone`, the request's `avoid`): a cell that just failed a grasp asks again
with that grasp's pixel, and no grasp within the zone's radius of it is answered, so the next
attempt goes elsewhere instead of repeating the failure on an unchanged scene.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np

from .geometry import (
    PixelGrasp,
    TablePlane,
    WorldGrasp,
    pixel_grasp_to_world,
)
from .primitives import HandConstants, PrimitiveChoice, select_primitive
from .view import NetworkView

#: card output.height_sigma of a model whose height_logvar map is the log-variance of height_m / height_scale_m.
HEIGHT_SIGMA_ENCODING = "logvar_normalised"
DEFAULT_OUTPUT_SPEC = {"width_scale_px": 150.0, "height_scale_m": 0.2, "height_sigma": HEIGHT_SIGMA_ENCODING}
DEFAULT_POSTPROCESS = {"gaussian_sigma_px": 2.0, "min_distance_px": 10, "threshold": 0.05,
                       "plateau_rel": 0.3, "maxima_window_px": 41, "max_opening_m": 0.095}


@dataclass(frozen=True)
class AvoidZone:
    """Discs of the network view no grasp may fall in: centres (n, 2) view pixels (x, y), radius px."""

    centres: np.ndarray
    radius_px: float

    def mask(self, shape: tuple[int, int]) -> np.ndarray:
        """(H, W) bool: True inside any disc."""
        ys, xs = np.mgrid[0:shape[0], 0:shape[1]]
        out = np.zeros(shape, bool)
        for cx, cy in np.asarray(self.centres, np.float64).reshape(-1, 2):
            out |= (xs - cx) ** 2 + (ys - cy) ** 2 <= self.radius_px ** 2
        return out


@dataclass
class GraspMaps:
    """Decoded maps of one crop (S, S): quality 0..1, angle rad, width px, height m (or None),
    height_sigma_m: the height's standard deviation, m (None when the model has no height_logvar).

    angle None: 0.5 * atan2(sin2, cos2), computed on first read (grasp detection reads cos2 and sin2
    around each grasp only, so the service never pays for the whole map's atan2)."""

    quality: np.ndarray
    angle: np.ndarray | None
    width_px: np.ndarray
    height_m: np.ndarray | None
    cos2: np.ndarray
    sin2: np.ndarray
    height_sigma_m: np.ndarray | None = None


def _angle_map(self: GraspMaps) -> np.ndarray:
    if self._angle is None:
        self._angle = 0.5 * np.arctan2(self.sin2, self.cos2)
    return self._angle


def _set_angle_map(self: GraspMaps, value: np.ndarray | None) -> None:
    self._angle = value


GraspMaps.angle = property(_angle_map, _set_angle_map)  # after @dataclass: __init__ assigns through it


def _plane(a) -> np.ndarray:
    a = np.asarray(a, dtype=np.float32)
    while a.ndim > 2:
        a = a[0]
    return a


def decode_outputs(outputs: dict[str, np.ndarray], output_spec: dict | None = None) -> GraspMaps:
    """Raw network outputs (names quality, cos2, sin2, width[, height[, height_logvar]]) -> physical maps.

    height_logvar is read as the card's output.height_sigma says ("logvar_normalised", the default:
    sigma_m = exp(0.5 * logvar) * height_scale_m); a card with height_sigma null ignores it.
    """
    spec = {**DEFAULT_OUTPUT_SPEC, **(output_spec or {})}
    q = _plane(outputs["quality"])
    c, s = _plane(outputs["cos2"]), _plane(outputs["sin2"])
    w = _plane(outputs["width"]) * float(spec["width_scale_px"])
    h = outputs.get("height")
    h = _plane(h) * float(spec["height_scale_m"]) if h is not None else None
    lv, enc = outputs.get("height_logvar"), spec["height_sigma"]
    if enc not in (None, HEIGHT_SIGMA_ENCODING):
        raise ValueError(f"model card output.height_sigma must be {HEIGHT_SIGMA_ENCODING!r} or null, got {enc!r}")
    sigma = None
    if lv is not None and enc is not None and h is not None:
        sigma = np.exp(0.5 * _plane(lv)) * np.float32(spec["height_scale_m"])
    return GraspMaps(q, None, w, h, c, s, sigma)


@dataclass
class CropGrasp:
    """A grasp found in the crop: pixel grasp in crop coordinates, h* (m, NaN without H) and its
    standard deviation h_sigma (m, NaN when the model predicts none)."""

    grasp: PixelGrasp
    h_pred: float
    h_sigma: float = float("nan")


def _window(a: np.ndarray, x: int, y: int, r: int) -> np.ndarray:
    return a[max(0, y - r):y + r + 1, max(0, x - r):x + r + 1]


def _median(a: np.ndarray) -> float:
    """np.median of a small window, the same value (NaN if any is NaN; the mean of the two middle
    values, in the array's dtype, for an even count) without np.median's per-call overhead."""
    s = np.sort(a, axis=None)
    n = s.size
    if n == 0 or s[-1] != s[-1]:  # empty, or a NaN (sorted last)
        return float(np.median(a))
    if n % 2:
        return float(s[n // 2])
    mid = s[n // 2 - 1:n // 2 + 1]
    return float(mid.mean())


def detect_grasps(maps: GraspMaps, top_k: int = 5, postprocess: dict | None = None,
                   avoid: AvoidZone | None = None) -> list[CropGrasp]:
    """Ranked distinct grasps of a crop (paper Eq. 5-6, smoothed Q + connected components); no grasp
    lies in `avoid` (its smoothed quality is zeroed there before the maxima are found: empty when
    the zone covers the whole view)."""
    if top_k < 1:
        raise ValueError("top_k must be >= 1")
    cfg = {**DEFAULT_POSTPROCESS, **(postprocess or {})}
    q = np.nan_to_num(maps.quality, nan=0.0)
    sigma = float(cfg["gaussian_sigma_px"])
    qs = cv2.GaussianBlur(q, (0, 0), sigma) if sigma > 0 else q
    allowed = None
    if avoid is not None and len(avoid.centres):
        allowed = ~avoid.mask(qs.shape)
        if not allowed.any():
            return []
        qs = np.where(allowed, qs, np.float32(-1.0)).astype(qs.dtype, copy=False)
    md = int(cfg["min_distance_px"])
    k = 2 * max(1, int(cfg["maxima_window_px"]) // 2) + 1
    dil = cv2.dilate(qs, np.ones((k, k), np.uint8))
    maxima = (qs >= dil * (1.0 - float(cfg["plateau_rel"]))) & (qs > float(cfg["threshold"]))
    candidates: list[tuple[float, int, int]] = []
    if maxima.any():
        n, labels = cv2.connectedComponents(maxima.view(np.uint8), connectivity=8)
        ys, xs = np.nonzero(maxima)  # member pixels only: per-component work stays O(maxima)
        lab_of = labels[ys, xs]
        best = np.zeros(n, np.float32)
        np.maximum.at(best, lab_of, qs[ys, xs])
        # centroids as connectedComponentsWithStats gives them: exact integer sums / area, in float64
        area = np.bincount(lab_of, minlength=n)
        with np.errstate(invalid="ignore", divide="ignore"):  # label 0 (background) has no member here
            centroids = np.stack([np.bincount(lab_of, weights=xs, minlength=n) / area,
                                  np.bincount(lab_of, weights=ys, minlength=n) / area], axis=1)
        for lab in range(1, n):
            cx, cy = centroids[lab]
            xi, yi = int(round(cx)), int(round(cy))
            if labels[yi, xi] != lab:  # non-convex component: nearest member pixel to the centre
                mine = lab_of == lab
                j = int(np.argmin((xs[mine] - cx) ** 2 + (ys[mine] - cy) ** 2))
                xi, yi = int(xs[mine][j]), int(ys[mine][j])
            candidates.append((float(best[lab]), xi, yi))
    if not candidates:  # Eq. 5a: the arg-max of Q (outside the avoided zone) is always a grasp
        yi, xi = np.unravel_index(int(np.argmax(qs)), qs.shape)
        candidates.append((float(qs[yi, xi]), int(xi), int(yi)))
    candidates.sort(key=lambda t: -t[0])
    chosen: list[tuple[float, int, int]] = []
    for cand in candidates:
        if all((cand[1] - o[1]) ** 2 + (cand[2] - o[2]) ** 2 >= md * md for o in chosen):
            chosen.append(cand)
        if len(chosen) == top_k:
            break
    out = []
    for quality, x, y in chosen:
        c = float(_window(maps.cos2, x, y, 2).mean())
        s = float(_window(maps.sin2, x, y, 2).mean())
        angle = 0.5 * math.atan2(s, c)
        width = _median(_window(maps.width_px, x, y, 1))
        h = _median(_window(maps.height_m, x, y, 2)) if maps.height_m is not None else float("nan")
        hs = _median(_window(maps.height_sigma_m, x, y, 2)) if maps.height_sigma_m is not None else float("nan")
        out.append(CropGrasp(PixelGrasp(float(x), float(y), angle, max(width, 1.0),
                                        float(np.clip(quality, 0.0, 1.0))), h, hs))
    return out


def opening_limit_px(max_opening_m: float, resolution_m: float, table_distance_m: float, top_height_m: float) -> float:
    """The widest opening (m) in metric-view pixels at a top `top_height_m` (m, clipped to
    [0, table_distance_m / 2]) above a table `table_distance_m` (m) from the camera."""
    d = float(table_distance_m)
    h = min(max(float(top_height_m), 0.0), 0.5 * d) if math.isfinite(top_height_m) else 0.0
    return max_opening_m / resolution_m * (d / (d - h) if d > 0 else 1.0)


def limit_openings(grasps: list[CropGrasp], postprocess: dict | None, resolution_m: float | None,
                   table_distance_m: float, heights_m: list[float]) -> list[CropGrasp]:
    """`grasps` with each width capped at the opening limit (module docstring) at its top
    `heights_m[i]` (m above the table; NaN: the table). Unchanged without a metric view
    (resolution_m None), without a limit, or with an unknown table distance."""
    limit = {**DEFAULT_POSTPROCESS, **(postprocess or {})}.get("max_opening_m")
    if limit is None or resolution_m is None or not (math.isfinite(table_distance_m) and table_distance_m > 0):
        return grasps
    out = []
    for cg, h in zip(grasps, heights_m, strict=True):
        cap = opening_limit_px(float(limit), resolution_m, table_distance_m, h)
        g = cg.grasp
        if g.width > cap:
            cg = CropGrasp(PixelGrasp(g.x, g.y, g.angle, cap, g.quality, g.length), cg.h_pred, cg.h_sigma)
        out.append(cg)
    return out


@dataclass
class RankedGrasp:
    """One grasp of the answer, in the full image: see schemas.GraspOut for the wire form.

    depth_m: I_d at the grasp (filtered + inpainted, metres); table_depth_m: d_t there;
    h_pred: h* (m, NaN without a height head); h_meas: h_m (m above the table, NaN if unknown).
    depth_m is along the network view's axis (fsg.view; the source axis for a plain crop).
    """

    rank: int
    grasp: PixelGrasp
    h_pred: float
    h_meas: float
    depth_m: float
    table_depth_m: float
    primitive: PrimitiveChoice
    world: WorldGrasp | None
    h_sigma: float = float("nan")  # predicted spread of h* (m, 1 sigma), NaN without one


def _geometry_depth(z: float, view: NetworkView) -> float:
    """The view depth (m) a grasp's pose and opening are taken at: the reading z, but never beyond
    the table on a metric view (its table lies at camera_height_m along the view axis). A reading
    behind the table is a sensor artefact (refraction through glass: 0.4 m below it on the fuzzy
    sensor), and at its depth the grasp's opening and its offset from the optical axis grow with
    it (session 17: a 67 px opening became 153 mm). No reading (z <= 0): the table."""
    if not z > 0:
        return view.camera_height_m
    return min(z, view.camera_height_m) if not view.is_crop else z


def rank_grasps(maps: GraspMaps, view: NetworkView, depth_view: np.ndarray, plane: TablePlane,
                T_world_camera: np.ndarray | None = None, hand: HandConstants = HandConstants(), top_k: int = 5,
                postprocess: dict | None = None, z_rule: str = "paper", use_sigma: bool = True,
                avoid: AvoidZone | None = None) -> list[RankedGrasp]:
    """Maps of the network view -> ranked grasps in the uploaded image's pixels with heights,
    primitive and world pose (Eq. 3 through the view camera, fsg.view: exact for a tilted camera).

    depth_view: filled view depth (m along the view axis). Without a height head (baselines) h* is
    the measured height, so the primitive follows the depth reading alone; use_sigma=False ignores
    the height's predicted spread (the ablation); avoid: view-pixel discs no grasp may fall in.
    """
    vcam = view.view_camera(T_world_camera)
    vcam_source = view.view_camera()  # view pixels -> source camera frame
    results = []
    for rank, cg in enumerate(detect_grasps(maps, top_k, postprocess, avoid), start=1):
        g = cg.grasp
        z = _median(_window(depth_view, int(g.x), int(g.y), 1))
        h_meas = float(plane.height_of(vcam_source.pixel_to_world(g.x, g.y, z))) if z > 0 else float("nan")
        h_pred = cg.h_pred if math.isfinite(cg.h_pred) else h_meas
        if not math.isfinite(h_pred):
            h_pred = 0.0
        (cg,) = limit_openings([cg], postprocess, view.resolution_m, view.camera_height_m, [h_pred])
        g = cg.grasp
        z_geo = _geometry_depth(z, view)
        full = view.grasp_to_source(g, z_geo)
        d_t = float(plane.depth_at(view.source, full.x, full.y))
        h_sigma = float(getattr(cg, "h_sigma", float("nan")))
        sigma = h_sigma if (use_sigma and math.isfinite(h_sigma)) else None
        choice = select_primitive(h_pred, h_meas if math.isfinite(h_meas) else None, hand, z_rule,
                                  **({"h_sigma": sigma} if sigma is not None else {}))
        world = pixel_grasp_to_world(g, z_geo, vcam) if (T_world_camera is not None and z > 0) else None
        results.append(RankedGrasp(rank, full, h_pred, h_meas, z, d_t, choice, world, h_sigma))
    return results
