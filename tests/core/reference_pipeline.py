"""The pre- and post-processing as they were before issue 14's speed work, frozen: the oracle that
tests/core/test_pipeline_equivalence.py and tests/inference/test_answer_equivalence.py hold the
faster code to, bit for bit. Never "fix" this file to follow fsg: it is the old code, plain
expressions on whole arrays (fsg.preprocess / fsg.view / fsg.postprocess at commit 1382153).
"""

from __future__ import annotations

import math

import cv2
import numpy as np
from fsg.geometry import PixelGrasp, TablePlane, pixel_grasp_to_world, wrap_angle
from fsg.postprocess import DEFAULT_POSTPROCESS, CropGrasp, GraspMaps, RankedGrasp
from fsg.preprocess import FilterConfig, PreprocessError
from fsg.primitives import HandConstants, select_primitive
from fsg.view import NetworkView

# ----------------------------------------------------------------------------- fsg.preprocess


def _valid(d):
    return np.isfinite(d) & (d > 0)


def _axis_slice(axis, start, stop):
    return (slice(None), slice(start, stop)) if axis == 1 else (slice(start, stop), slice(None))


def recursive_pass(y, valid, alpha, delta, axis=1, reverse=False, span=16):
    n = y.shape[axis]
    prev, cur = _axis_slice(axis, None, n - 1), _axis_slice(axis, 1, None)
    diff = y[cur] - y[prev]
    link = valid[cur] & valid[prev] & (np.abs(diff) < delta)
    a = np.zeros_like(y)
    e = np.zeros_like(y)
    c = np.float32(1.0 - alpha)
    if not reverse:
        a[cur] = link * c
        e[cur] = -a[cur] * diff
    else:
        a[prev] = link * c
        e[prev] = a[prev] * diff
    s = 1
    while s < min(span, n):
        near, far = _axis_slice(axis, s, None), _axis_slice(axis, None, n - s)
        if reverse:
            near, far = far, near
        e[near] += a[near] * e[far]
        a[near] *= a[far]
        s *= 2
    e += y
    return e


def spatial_filter(depth, alpha=0.5, delta=0.02, iterations=1):
    d = np.asarray(depth, dtype=np.float32)
    valid = _valid(d)
    y = np.where(valid, d, 0).astype(np.float32)
    for _ in range(iterations):
        for axis, reverse in ((1, False), (1, True), (0, False), (0, True)):
            y = recursive_pass(y, valid, alpha, delta, axis, reverse)
    y[~valid] = 0
    return y


class TemporalFilter:
    def __init__(self, alpha=0.4, delta=0.02, persistence=2):
        self.alpha, self.delta, self.persistence = alpha, delta, persistence
        self._state = self._age = None

    def __call__(self, depth):
        d = np.asarray(depth, dtype=np.float32)
        valid = _valid(d)
        if self._state is None or self._state.shape != d.shape:
            self._state = np.where(valid, d, 0).astype(np.float32)
            self._age = np.where(valid, 0, self.persistence + 1).astype(np.int32)
            return self._state.copy()
        prev, prev_ok = self._state, self._age <= self.persistence
        blend = valid & prev_ok & (np.abs(d - prev) < self.delta)
        out = np.where(valid, d, 0).astype(np.float32)
        out[blend] = self.alpha * d[blend] + (1 - self.alpha) * prev[blend]
        hold = ~valid & prev_ok
        out[hold] = prev[hold]
        self._age = np.where(valid, 0, self._age + 1)
        self._state = out
        return out.copy()


def filter_depth(depth_m, box=None, filters=FilterConfig(), temporal=None):
    d = np.asarray(depth_m, dtype=np.float32)
    if d.ndim != 2:
        raise PreprocessError(f"depth must be 2-D, got shape {d.shape}", "depth")
    if not _valid(d).any():
        raise PreprocessError("depth image has no valid pixel", "depth")
    if temporal is not None:
        d = temporal(d)
    full = np.where(_valid(d), d, np.float32(0)).astype(np.float32, copy=False)
    if filters.spatial:
        h, w = full.shape
        x0, y0, x1, y1 = box or (0, 0, w, h)
        full[y0:y1, x0:x1] = spatial_filter(full[y0:y1, x0:x1], filters.spatial_alpha,
                                            filters.spatial_delta, filters.spatial_iterations)
    return full


def view_depth(depth_m, view, filters=FilterConfig(), temporal=None, filter_margin=8):
    filtered = filter_depth(depth_m, view.source_bbox(filter_margin), filters, temporal)
    return filtered, inpaint(warp_depth(view, filtered))


# ----------------------------------------------------------------------------- fsg.view


def H_vs(view: NetworkView):
    return view.K @ view.R_sv.T @ np.linalg.inv(view.source.K)


def _apply_h(H, u, v):
    u, v = np.broadcast_arrays(np.asarray(u, np.float64), np.asarray(v, np.float64))
    w = H[2, 0] * u + H[2, 1] * v + H[2, 2]
    return (H[0, 0] * u + H[0, 1] * v + H[0, 2]) / w, (H[1, 0] * u + H[1, 1] * v + H[1, 2]) / w


def view_to_source(view, u, v):
    return _apply_h(np.linalg.inv(H_vs(view)), u, v)


def depth_factor(view):
    if view.is_crop:
        return np.ones((view.size, view.size), np.float32)
    vv, uu = np.mgrid[0:view.size, 0:view.size].astype(np.float64)
    r_sz = (view.R_sv[2, 0] * (uu - view.cx) / view.fx + view.R_sv[2, 1] * (vv - view.cy) / view.fy
            + view.R_sv[2, 2])
    return (1.0 / r_sz).astype(np.float32)


def warp_depth(view, depth_s):
    d = np.asarray(depth_s, np.float32)
    if view.is_crop:
        return np.ascontiguousarray(d[view.y0:view.y0 + view.size, view.x0:view.x0 + view.size])
    valid = (np.isfinite(d) & (d > 0)).astype(np.float32)
    num = cv2.warpPerspective(np.where(valid > 0, d, 0).astype(np.float32), H_vs(view), (view.size, view.size),
                              flags=cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT, borderValue=0)
    den = cv2.warpPerspective(valid, H_vs(view), (view.size, view.size), flags=cv2.INTER_LINEAR,
                              borderMode=cv2.BORDER_CONSTANT, borderValue=0)
    with np.errstate(divide="ignore", invalid="ignore"):
        z = np.where(den >= 0.5, num / np.maximum(den, 1e-6), 0).astype(np.float32)
    return z * depth_factor(view)


def grasp_to_source(view, g, z_v):
    if view.is_crop:
        return PixelGrasp(g.x + view.x0, g.y + view.y0, g.angle, g.width, g.quality, g.length)
    d = np.array([math.cos(g.angle), -math.sin(g.angle)])
    e = np.array([math.sin(g.angle), math.cos(g.angle)])
    half, jaw = g.width / 2.0, g.jaw_length / 2.0
    pts = np.array([[g.x, g.y], [g.x - d[0] * half, g.y - d[1] * half], [g.x + d[0] * half, g.y + d[1] * half],
                    [g.x - e[0] * jaw, g.y - e[1] * jaw], [g.x + e[0] * jaw, g.y + e[1] * jaw]])
    u, v = view_to_source(view, pts[:, 0], pts[:, 1])
    dx, dy = u[2] - u[1], v[2] - v[1]
    length = float(math.hypot(u[4] - u[3], v[4] - v[3]))
    return PixelGrasp(float(u[0]), float(v[0]), wrap_angle(math.atan2(-dy, dx)), float(math.hypot(dx, dy)),
                      g.quality, length if length > 0 else None)


# ----------------------------------------------------------------------------- fsg.postprocess


def _window(a, x, y, r):
    return a[max(0, y - r):y + r + 1, max(0, x - r):x + r + 1]


def detect_grasps(maps: GraspMaps, top_k=5, postprocess=None):
    cfg = {**DEFAULT_POSTPROCESS, **(postprocess or {})}
    q = np.nan_to_num(maps.quality, nan=0.0)
    sigma = float(cfg["gaussian_sigma_px"])
    qs = cv2.GaussianBlur(q, (0, 0), sigma) if sigma > 0 else q
    md = int(cfg["min_distance_px"])
    k = 2 * max(1, int(cfg["maxima_window_px"]) // 2) + 1
    dil = cv2.dilate(qs, np.ones((k, k), np.uint8))
    maxima = (qs >= dil * (1.0 - float(cfg["plateau_rel"]))) & (qs > float(cfg["threshold"]))
    candidates = []
    if maxima.any():
        n, labels, _, centroids = cv2.connectedComponentsWithStats(maxima.astype(np.uint8), connectivity=8)
        ys, xs = np.nonzero(maxima)
        lab_of = labels[ys, xs]
        best = np.zeros(n, np.float32)
        np.maximum.at(best, lab_of, qs[ys, xs])
        for lab in range(1, n):
            cx, cy = centroids[lab]
            xi, yi = int(round(cx)), int(round(cy))
            if labels[yi, xi] != lab:
                mine = lab_of == lab
                j = int(np.argmin((xs[mine] - cx) ** 2 + (ys[mine] - cy) ** 2))
                xi, yi = int(xs[mine][j]), int(ys[mine][j])
            candidates.append((float(best[lab]), xi, yi))
    if not candidates:
        yi, xi = np.unravel_index(int(np.argmax(qs)), qs.shape)
        candidates.append((float(qs[yi, xi]), int(xi), int(yi)))
    candidates.sort(key=lambda t: -t[0])
    chosen = []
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
        width = float(np.median(_window(maps.width_px, x, y, 1)))
        h = float(np.median(_window(maps.height_m, x, y, 2))) if maps.height_m is not None else float("nan")
        hs = float(np.median(_window(maps.height_sigma_m, x, y, 2))) if maps.height_sigma_m is not None \
            else float("nan")
        out.append(CropGrasp(PixelGrasp(float(x), float(y), angle, max(width, 1.0),
                                        float(np.clip(quality, 0.0, 1.0))), h, hs))
    return out


def rank_grasps(maps, view: NetworkView, depth_view, plane: TablePlane, T_world_camera=None,
                hand=HandConstants(), top_k=5, postprocess=None, z_rule="paper", use_sigma=True):
    vcam = view.view_camera(T_world_camera)
    vcam_source = view.view_camera()
    results = []
    for rank, cg in enumerate(detect_grasps(maps, top_k, postprocess), start=1):
        g = cg.grasp
        z = float(np.median(_window(depth_view, int(g.x), int(g.y), 1)))
        full = grasp_to_source(view, g, z) if z > 0 else grasp_to_source(view, g, view.camera_height_m)
        d_t = float(plane.depth_at(view.source, full.x, full.y))
        h_meas = float(plane.height_of(vcam_source.pixel_to_world(g.x, g.y, z))) if z > 0 else float("nan")
        h_pred = cg.h_pred if math.isfinite(cg.h_pred) else h_meas
        if not math.isfinite(h_pred):
            h_pred = 0.0
        h_sigma = float(getattr(cg, "h_sigma", float("nan")))
        sigma = h_sigma if (use_sigma and math.isfinite(h_sigma)) else None
        choice = select_primitive(h_pred, h_meas if math.isfinite(h_meas) else None, hand, z_rule,
                                  **({"h_sigma": sigma} if sigma is not None else {}))
        world = pixel_grasp_to_world(g, z, vcam) if (T_world_camera is not None and z > 0) else None
        results.append(RankedGrasp(rank, full, h_pred, h_meas, z, d_t, choice, world, h_sigma))
    return results


# ----------------------------------------------------------------------------- fsg_inference.decode


def decode_depth_png(data: bytes, depth_scale: float) -> np.ndarray:
    img = cv2.imdecode(np.frombuffer(data, np.uint8), cv2.IMREAD_UNCHANGED)
    depth = img.astype(np.float32)
    depth *= np.float32(depth_scale)
    return depth


def normalise_input(rgb, depth, spec=None):
    from fsg.preprocess import DEFAULT_INPUT_SPEC

    spec = spec or DEFAULT_INPUT_SPEC
    channels = spec.get("channels", DEFAULT_INPUT_SPEC["channels"])
    norm = spec.get("normalisation", DEFAULT_INPUT_SPEC["normalisation"])
    clip = float(norm.get("depth_clip", 1.0))
    d = np.asarray(depth, dtype=np.float32)
    dn = np.clip(d - np.float32(d.mean()), -clip, clip).astype(np.float32, copy=False)
    planes = {"depth": dn}
    if any(c in ("r", "g", "b") for c in channels):
        if rgb is None:
            raise PreprocessError("this model needs an RGB image", "rgb")
        c = np.asarray(rgb)
        mean = float(c.mean(dtype=np.float64)) / 255.0
        planar = np.moveaxis(c, -1, 0).astype(np.float32)
        planar *= np.float32(1.0 / 255.0)
        planar -= np.float32(mean)
        planes.update(r=planar[0], g=planar[1], b=planar[2])
    return np.stack([planes[name] for name in channels], axis=0)


def inpaint(depth, radius=1):
    d = np.asarray(depth, dtype=np.float32)
    invalid = ~_valid(d)
    if invalid.all():
        raise PreprocessError("depth has no valid pixel in the crop", "depth")
    if not invalid.any():
        return d.copy()
    dp = cv2.copyMakeBorder(np.where(invalid, 0, d), 1, 1, 1, 1, cv2.BORDER_DEFAULT)
    mask = cv2.copyMakeBorder(invalid.astype(np.uint8), 1, 1, 1, 1, cv2.BORDER_DEFAULT)
    scale = float(np.abs(dp).max())
    out = cv2.inpaint((dp / scale).astype(np.float32), mask, radius, cv2.INPAINT_NS)
    return (out[1:-1, 1:-1] * scale).astype(np.float32)


def decode_depth_npy(data: bytes, offset: int, shape: tuple[int, int], fortran: bool = False) -> np.ndarray:
    arr = np.frombuffer(data, dtype="<f4", count=shape[0] * shape[1], offset=offset)
    arr = arr.reshape(shape, order="F" if fortran else "C")
    depth = np.array(arr, dtype=np.float32, order="C")
    with np.errstate(invalid="ignore"):
        depth[~(np.isfinite(depth) & (depth > 0))] = 0.0
    return depth
