"""Pre-processing of an RGB-D frame for the network (paper Sec. III-C), shared by the service,
training and evaluation so all of them see exactly the same input.

Pipeline: spatial edge-preserving filter (RealSense-equivalent) -> optional temporal filter
(per stream) -> 300 x 300 crop -> OpenCV inpainting of invalid depth -> normalisation from the
model card's "input" section. Depth in metres, invalid = 0 or NaN.

RealSense-equivalent filter behaviour (librealsense rs2 spatial / temporal filters):
- spatial: a recursive 1-D exponential filter run left->right, right->left, top->bottom,
  bottom->top; a neighbour is blended only when both are valid and their (raw) difference is below
  `delta` (metres; librealsense "smooth delta" of 20 depth units at 1 mm/unit), so edges survive:
  y[i] = alpha * x[i] + (1 - alpha) * y[i-1]. Defaults alpha = 0.5, delta = 0.02 m, 1 iteration
  (librealsense: alpha 0.5, delta 20, magnitude 2). Invalid pixels stay invalid (hole filling is
  left to inpainting).
- temporal: y_t = alpha * x_t + (1 - alpha) * y_{t-1} where both are valid and |x_t - y_{t-1}| <
  delta, else x_t; a pixel invalid now but valid in the last `persistence` frames keeps its last
  value (librealsense "valid in 2 of last 3"-like persistence). Defaults alpha = 0.4, delta = 0.02 m.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import cv2
import numpy as np

from .geometry import CameraIntrinsics, GeometryError, TablePlane
from .view import WINDOW_MARGIN, NetworkView

INPUT_SIZE = 300
DEFAULT_INPUT_SPEC = {
    "size": INPUT_SIZE,
    "channels": ["depth", "r", "g", "b"],
    "normalisation": {"depth": "subtract_mean_clip", "depth_clip": 1.0, "rgb": "scale_1_255_subtract_mean"},
}


#: card "normalisation"."rgb" values (`normalise_input`)
RGB_NORMALISATIONS = ("scale_1_255_subtract_mean", "standardise")
#: floor of the colour spread `standardise` divides by (0..1 units: 2 levels of 255), so a flat
#: crop's noise is not blown up
RGB_STD_FLOOR = 2.0 / 255.0


class PreprocessError(ValueError):
    """Input that cannot be pre-processed (e.g. all depth invalid); `field` names the culprit."""

    def __init__(self, message: str, field: str | None = None):
        super().__init__(message)
        self.field = field


# ----------------------------------------------------------------------------- filters

def _valid(d: np.ndarray) -> np.ndarray:
    return np.isfinite(d) & (d > 0)


#: neighbours one recursive pass weighs (a power of two; the recursive doubling's reach)
SPAN = 16


def _flat_pass(y: np.ndarray, pair_valid: np.ndarray, alpha: float, delta: float, unit: int, n: int,
               reverse: bool, span: int, work: tuple[np.ndarray, np.ndarray, np.ndarray]) -> np.ndarray:
    """One pass of `_recursive_pass` on a flat C-order image: neighbours `unit` elements apart (1:
    along rows, which must be padded on the left by at least span / 2 invalid zeros so no weight
    crosses from one row into the next; the row length: along columns), n of them along the axis.
    pair_valid[k]: pixels k and k + unit both valid. work: three float32 arrays of y's size
    (e, a, t) to compute in; e is returned. Every slice is one contiguous run, so each numpy
    operation is a single loop over the image (row by row, a horizontal pass costs 2.5 x)."""
    N = y.size
    lo, hi = slice(None, N - unit), slice(unit, None)
    src, dst, edge = (hi, lo, slice(N - unit, None)) if reverse else (lo, hi, slice(None, unit))
    e, a, t = work
    d = np.subtract(y[src], y[dst], out=e[dst])  # x[j] - x[i], j the neighbour that i follows
    link = np.abs(d) < delta
    link &= pair_valid
    np.multiply(link, np.float32(1.0 - alpha), out=a[dst])
    d *= a[dst]  # e[i] = a[i] (x[j] - x[i]); -a[i] (x[i] - x[j]) differs only in a zero's sign
    a[edge] = 0
    e[edge] = 0
    s, last = 1, min(span, n)
    while s < last:
        k = s * unit
        near, far = (slice(None, N - k), slice(k, None)) if reverse else (slice(k, None), slice(None, N - k))
        e[near] += np.multiply(a[near], e[far], out=t[near])
        if 2 * s < last:  # the last step's weights are never read
            a[near] *= a[far]
        s *= 2
    e += y
    return e


def _padded(a: np.ndarray, pad: int, fill) -> np.ndarray:
    """(H, W) -> (H, pad + W), `fill` in the first `pad` columns."""
    out = np.empty((a.shape[0], pad + a.shape[1]), a.dtype)
    out[:, :pad] = fill
    out[:, pad:] = a
    return out


def _recursive_pass(y: np.ndarray, valid: np.ndarray, alpha: float, delta: float, axis: int = 1,
                    reverse: bool = False, span: int = SPAN) -> np.ndarray:
    """One recursive pass along `axis` (increasing index, or decreasing when `reverse`).

    Forward: y[i] = alpha * x[i] + (1 - alpha) * y[i-1] where x[i] and x[i-1] are valid and closer
    than delta, else y[i] = x[i] (backward: the same with i+1). In residuals e = y - x the
    recurrence is e[i] = a[i] * (e[i-1] + x[i-1] - x[i]) with a[i] = (1 - alpha) * link(i-1, i),
    evaluated by recursive doubling over `span` (a power of two) neighbours (`_flat_pass`). The
    dropped tail weighs (1 - alpha) ** span (1.5e-5 for alpha 0.5) times a residual below delta,
    i.e. sub-micrometre. (`spatial_filter` runs its four passes on one padded image.)
    """
    p = span // 2
    Y, V = _padded(np.asarray(y, np.float32), p, 0), _padded(valid, p, False)
    unit = 1 if axis == 1 else Y.shape[1]
    v = V.ravel()
    work = tuple(np.empty(Y.size, np.float32) for _ in range(3))
    e = _flat_pass(Y.ravel(), v[unit:] & v[:-unit], alpha, delta, unit, y.shape[axis], reverse, span, work)
    return e.reshape(Y.shape)[:, p:].copy()


def spatial_filter(depth: np.ndarray, alpha: float = 0.5, delta: float = 0.02, iterations: int = 1) -> np.ndarray:
    """Edge-preserving spatial filter; returns float32 metres with invalid pixels 0.

    Passes in the librealsense order: left -> right, right -> left, top -> bottom, bottom -> top,
    each `_recursive_pass`, all on one copy of the image padded on the left by span / 2 invalid
    zeros (`_flat_pass`): the same values, bit for bit, as pass by pass on the image."""
    if not (0 < alpha <= 1) or delta <= 0 or iterations < 0:
        raise ValueError("spatial filter needs 0 < alpha <= 1, delta > 0, iterations >= 0")
    d = np.asarray(depth, dtype=np.float32)
    valid = _valid(d)
    h, w = d.shape
    p = SPAN // 2
    Y, V = _padded(np.where(valid, d, np.float32(0)), p, 0), _padded(valid, p, False)
    y, v, row = Y.ravel(), V.ravel(), w + p
    pairs = {1: v[1:] & v[:-1], row: v[row:] & v[:-row]}
    spare, a, t = (np.empty_like(y) for _ in range(3))
    for _ in range(iterations):
        for unit, n, reverse in ((1, w, False), (1, w, True), (row, h, False), (row, h, True)):
            y, spare = _flat_pass(y, pairs[unit], alpha, delta, unit, n, reverse, SPAN, (spare, a, t)), y
    out = y.reshape(h, row)[:, p:].copy()
    out[~valid] = 0
    return out


@dataclass
class TemporalFilter:
    """Per-stream temporal filter (see module docstring); keep one instance per camera stream."""

    alpha: float = 0.4
    delta: float = 0.02
    persistence: int = 2
    _state: np.ndarray | None = field(default=None, repr=False)
    _age: np.ndarray | None = field(default=None, repr=False)

    def reset(self) -> None:
        self._state = None
        self._age = None

    def __call__(self, depth: np.ndarray) -> np.ndarray:
        d = np.asarray(depth, dtype=np.float32)
        valid = _valid(d)
        if self._state is None or self._state.shape != d.shape:
            self._state = np.where(valid, d, 0).astype(np.float32)
            self._age = np.where(valid, 0, self.persistence + 1).astype(np.int32)
            return self._state.copy()
        prev, prev_ok = self._state, self._age <= self.persistence
        # Whole-frame arithmetic and masked copies instead of gathers and scatters through boolean
        # indices: the same values per pixel (the blend computed everywhere, kept where it applies).
        blend = np.abs(d - prev) < self.delta
        blend &= valid
        blend &= prev_ok
        out = np.where(valid, d, np.float32(0)).astype(np.float32, copy=False)
        np.copyto(out, self.alpha * d + (1 - self.alpha) * prev, casting="same_kind", where=blend)
        hold = np.invert(valid)
        hold &= prev_ok
        np.copyto(out, prev, where=hold)
        self._age = np.where(valid, 0, self._age + 1)
        self._state = out
        return out.copy()


# ----------------------------------------------------------------------------- crop / inpaint

@dataclass(frozen=True)
class Roi:
    """Top-left corner (x0, y0) and size of the square network crop, in full-image pixels."""

    x0: int
    y0: int
    size: int = INPUT_SIZE


def centred_roi(width: int, height: int, size: int = INPUT_SIZE) -> Roi:
    if width < size or height < size:
        raise PreprocessError(f"image {width}x{height} is smaller than the {size}x{size} network input", "rgb")
    return Roi((width - size) // 2, (height - size) // 2, size)


def check_roi(roi: Roi, width: int, height: int) -> Roi:
    if roi.x0 < 0 or roi.y0 < 0 or roi.x0 + roi.size > width or roi.y0 + roi.size > height:
        raise PreprocessError(
            f"ROI x0={roi.x0}, y0={roi.y0}, size={roi.size} is outside the {width}x{height} image", "roi")
    return roi


def content_roi(depth: np.ndarray, intrinsics: CameraIntrinsics, plane: TablePlane,
                min_height: float = 0.004, size: int = INPUT_SIZE) -> Roi:
    """A crop centred on what stands above the table (falls back to the image centre)."""
    d = np.asarray(depth, dtype=np.float64)
    h, w = d.shape
    vv, uu = np.mgrid[0:h:4, 0:w:4]
    z = d[::4, ::4]
    ok = np.isfinite(z) & (z > 0)
    pts = np.stack([(uu - intrinsics.cx) * z / intrinsics.fx, (vv - intrinsics.cy) * z / intrinsics.fy, z], -1)
    above = ok & (plane.height_of(pts) > min_height)
    if above.sum() < 4:
        return centred_roi(w, h, size)
    cx, cy = float(uu[above].mean()), float(vv[above].mean())
    x0 = int(np.clip(round(cx - size / 2), 0, w - size))
    y0 = int(np.clip(round(cy - size / 2), 0, h - size))
    return Roi(x0, y0, size)


def crop(image: np.ndarray, roi: Roi) -> np.ndarray:
    return image[roi.y0:roi.y0 + roi.size, roi.x0:roi.x0 + roi.size]


def inpaint_depth(depth: np.ndarray, radius: int = 1) -> np.ndarray:
    """Fill invalid depth (0 / NaN) with OpenCV Navier-Stokes inpainting, as GG-CNN does.

    Returns float32 metres, all pixels valid. Raises PreprocessError if nothing is valid.
    """
    d = np.asarray(depth, dtype=np.float32)
    invalid = ~_valid(d)
    if invalid.all():
        raise PreprocessError("depth has no valid pixel in the crop", "depth")
    if not invalid.any():
        return d.copy()
    # Pad by one pixel so borders inpaint well; OpenCV inpaint on float32 needs values ~<= 1.
    dp = cv2.copyMakeBorder(np.where(invalid, 0, d), 1, 1, 1, 1, cv2.BORDER_DEFAULT)
    mask = cv2.copyMakeBorder(invalid.astype(np.uint8), 1, 1, 1, 1, cv2.BORDER_DEFAULT)
    scale = float(np.abs(dp).max())
    out = cv2.inpaint((dp / scale).astype(np.float32, copy=False), mask, radius, cv2.INPAINT_NS)
    return (out[1:-1, 1:-1] * scale).astype(np.float32, copy=False)


# ----------------------------------------------------------------------------- normalisation

def rgb_normalisation(spec: dict | None) -> str:
    """The colour normalisation an input spec (a card's "input") names, one of `RGB_NORMALISATIONS`
    (GG-CNN's where it names none); KeyError naming normalisation.rgb and the value for any other."""
    norm = (spec or DEFAULT_INPUT_SPEC).get("normalisation", DEFAULT_INPUT_SPEC["normalisation"])
    name = norm.get("rgb", DEFAULT_INPUT_SPEC["normalisation"]["rgb"])
    if name not in RGB_NORMALISATIONS:
        raise KeyError(f"normalisation.rgb {name!r}")
    return name


def normalise_input(rgb: np.ndarray | None, depth: np.ndarray, spec: dict | None = None) -> np.ndarray:
    """Network input (C, S, S) float32 from an RGB crop (S, S, 3) uint8 and a filled depth crop (m).

    GG-CNN normalisation: depth - mean(depth), clipped to [-clip, clip]. RGB as the card's
    normalisation.rgb says (`RGB_NORMALISATIONS`): "scale_1_255_subtract_mean" (GG-CNN): rgb / 255
    minus one global mean over the crop; "standardise": rgb / 255 minus each channel's own mean over
    the crop, divided by one spread over the three channels (their RMS about those means, at least
    `RGB_STD_FLOOR`), so a faint colour step counts alike under any exposure, contrast, table
    colour or white balance. Channel order from spec["channels"] (e.g. [depth, r, g, b]).
    """
    spec = spec or DEFAULT_INPUT_SPEC
    channels = spec.get("channels", DEFAULT_INPUT_SPEC["channels"])
    norm = spec.get("normalisation", DEFAULT_INPUT_SPEC["normalisation"])
    clip = float(norm.get("depth_clip", 1.0))
    d = np.asarray(depth, dtype=np.float32)
    depth_mean = np.float32(d.mean())
    if any(c in ("r", "g", "b") for c in channels):
        if rgb is None:
            raise PreprocessError("this model needs an RGB image", "rgb")
        c = np.asarray(rgb)
        # each colour plane = value * scale - offsets[channel]
        if rgb_normalisation(spec) == "standardise":
            ch = c.reshape(-1, 3).astype(np.float64)
            means = ch.mean(axis=0) / 255.0
            spread = max(float(np.sqrt(((ch / 255.0 - means) ** 2).mean())), RGB_STD_FLOOR)
            scale = np.float32(1.0 / (255.0 * spread))
            offsets = means.astype(np.float32) * np.float32(255.0) * scale
        else:
            scale = np.float32(1.0 / 255.0)
            offsets = np.full(3, np.float32(float(c.mean(dtype=np.float64)) / 255.0), np.float32)
    unknown = [name for name in channels if name not in ("depth", "r", "g", "b")]
    if unknown:
        raise KeyError(unknown[0])
    # Each channel is written once, straight into the network input (no per-plane arrays stacked).
    out = np.empty((len(channels), *d.shape), np.float32)
    for i, name in enumerate(channels):
        plane = out[i]
        if name == "depth":
            np.subtract(d, depth_mean, out=plane)
            np.clip(plane, -clip, clip, out=plane)
        else:
            k = "rgb".index(name)
            plane[...] = c[..., k]  # uint8 -> float32, exact
            plane *= scale
            plane -= offsets[k]
    return out


# ----------------------------------------------------------------------------- whole pipeline

@dataclass
class Preprocessed:
    """Output of `preprocess_frame` / `preprocess_view`.

    net_input: (C, S, S) float32; depth_filled: (S, S) float32 metres along the view axis
    (filtered + inpainted; for a plain crop the source depth); depth_filtered_full: (H, W) metres
    after the spatial/temporal filters (0 invalid); rgb_crop: the colour image in the view;
    view: the network view (fsg.view); roi: its plain-crop Roi (x0, y0 of the view's source box).
    """

    net_input: np.ndarray
    depth_filled: np.ndarray
    depth_filtered_full: np.ndarray
    rgb_crop: np.ndarray | None
    roi: Roi
    view: NetworkView | None = None


@dataclass(frozen=True)
class FilterConfig:
    """Spatial / temporal filter parameters (see module docstring)."""

    spatial: bool = True
    spatial_alpha: float = 0.5
    spatial_delta: float = 0.02
    spatial_iterations: int = 1
    temporal_alpha: float = 0.4
    temporal_delta: float = 0.02


def _checked_depth(depth_m: np.ndarray, box: tuple[int, int, int, int] | None = None) -> np.ndarray:
    """float32 (H, W) depth; PreprocessError without a valid pixel (looked for in `box` first)."""
    d = np.asarray(depth_m, dtype=np.float32)
    if d.ndim != 2:
        raise PreprocessError(f"depth must be 2-D, got shape {d.shape}", "depth")
    if box is not None and _valid(d[box[1]:box[3], box[0]:box[2]]).any():
        return d
    if not _valid(d).any():
        raise PreprocessError("depth image has no valid pixel", "depth")
    return d


def filter_depth(depth_m: np.ndarray, box: tuple[int, int, int, int] | None = None,
                 filters: FilterConfig = FilterConfig(), temporal: TemporalFilter | None = None) -> np.ndarray:
    """Temporal filter (whole frame) then the spatial filter on box = (x0, y0, x1, y1) source pixels
    (the whole image when None): metres, 0 invalid, a new array."""
    d = _checked_depth(depth_m)
    if temporal is not None:
        d = temporal(d)
    full = np.where(_valid(d), d, np.float32(0)).astype(np.float32, copy=False)
    if filters.spatial:
        h, w = full.shape
        x0, y0, x1, y1 = box or (0, 0, w, h)
        full[y0:y1, x0:x1] = spatial_filter(full[y0:y1, x0:x1], filters.spatial_alpha,
                                            filters.spatial_delta, filters.spatial_iterations)
    return full


def view_depth(depth_m: np.ndarray, view: NetworkView, filters: FilterConfig = FilterConfig(),
               temporal: TemporalFilter | None = None, filter_margin: int = 8) -> tuple[np.ndarray, np.ndarray]:
    """The depth half of `preprocess_view`: (filtered full source depth, filled view depth), metres.
    The spatial filter runs where the view sees the image plus `filter_margin` px (all it can
    influence there)."""
    filtered = filter_depth(depth_m, view.source_bbox(filter_margin), filters, temporal)
    if filtered.shape != (view.source.height, view.source.width):  # not the view's image: warp it whole
        return filtered, inpaint_depth(view.warp_depth(filtered))
    x0, y0, x1, y1 = box = view.source_bbox(max(filter_margin, WINDOW_MARGIN))
    return filtered, inpaint_depth(view.warp_depth(filtered[y0:y1, x0:x1], box))


def view_depth_filled(depth_m: np.ndarray, view: NetworkView, filters: FilterConfig = FilterConfig(),
                      temporal: TemporalFilter | None = None, filter_margin: int = 8) -> np.ndarray:
    """The filled view depth of `view_depth` alone (what the service needs), the same array bit for
    bit, from the view's source window only: the validity mask, the filter and the warp see that
    window, never the whole frame (the temporal filter, when given, still takes the whole frame)."""
    if np.shape(depth_m) != (view.source.height, view.source.width):  # not the view's image
        return view_depth(depth_m, view, filters, temporal, filter_margin)[1]
    x0, y0, x1, y1 = box = view.source_bbox(max(filter_margin, WINDOW_MARGIN))
    d = _checked_depth(depth_m, box)
    if temporal is not None:
        d = temporal(d)
    w = d[y0:y1, x0:x1]
    win = np.where(_valid(w), w, np.float32(0)).astype(np.float32, copy=False)
    if filters.spatial:
        fx0, fy0, fx1, fy1 = view.source_bbox(filter_margin)
        part = (slice(fy0 - y0, fy1 - y0), slice(fx0 - x0, fx1 - x0))
        win[part] = spatial_filter(win[part], filters.spatial_alpha, filters.spatial_delta,
                                   filters.spatial_iterations)
    return inpaint_depth(view.warp_depth(win, box))


def preprocess_view(rgb: np.ndarray | None, depth_m: np.ndarray, view: NetworkView, spec: dict | None = None,
                    filters: FilterConfig = FilterConfig(), temporal: TemporalFilter | None = None,
                    filter_margin: int = 8) -> Preprocessed:
    """Filter the source depth, resample depth and colour into the network view (fsg.view), inpaint
    and normalise: what training, evaluation and the service feed the network."""
    filtered, filled = view_depth(depth_m, view, filters, temporal, filter_margin)
    rgb_v = view.warp_image(np.asarray(rgb)) if rgb is not None else None
    channels = (spec or DEFAULT_INPUT_SPEC).get("channels", DEFAULT_INPUT_SPEC["channels"])
    needs_rgb = any(c in ("r", "g", "b") for c in channels)
    net = normalise_input(rgb_v if needs_rgb else None, filled, spec)
    return Preprocessed(net, filled, filtered, rgb_v, Roi(view.x0, view.y0, view.size), view)


def preprocess_depth(depth_m: np.ndarray, roi: Roi | None = None, filters: FilterConfig = FilterConfig(),
                     temporal: TemporalFilter | None = None, filter_margin: int = 8) -> tuple[np.ndarray, np.ndarray, Roi]:
    """The depth half of `preprocess_frame` for a plain crop: (filtered full image, filled crop, roi)."""
    d = _checked_depth(depth_m)
    h, w = d.shape
    roi = check_roi(roi or centred_roi(w, h), w, h)
    box = (max(0, roi.x0 - filter_margin), max(0, roi.y0 - filter_margin),
           min(w, roi.x0 + roi.size + filter_margin), min(h, roi.y0 + roi.size + filter_margin))
    full = filter_depth(d, box, filters, temporal)
    return full, inpaint_depth(crop(full, roi)), roi


def preprocess_frame(rgb: np.ndarray | None, depth_m: np.ndarray, roi: Roi | None = None,
                     spec: dict | None = None, filters: FilterConfig = FilterConfig(),
                     temporal: TemporalFilter | None = None, filter_margin: int = 8) -> Preprocessed:
    """Filter, crop, inpaint and normalise one frame for a plain-crop model (full image in, network
    input out); metric models go through `preprocess_view`."""
    full, filled, roi = preprocess_depth(depth_m, roi, filters, temporal, filter_margin)
    rgb_crop = crop(np.asarray(rgb), roi) if rgb is not None else None
    net = normalise_input(rgb_crop, filled, spec)
    return Preprocessed(net, filled, full, rgb_crop, roi)


def _finite_positive(x: float) -> bool:
    return math.isfinite(x) and x > 0


def ensure_plane(depth_m: np.ndarray, intrinsics: CameraIntrinsics, plane: TablePlane | None,
                 max_points: int = 4000, iterations: int = 120) -> TablePlane:
    """The given table plane, or one fitted robustly from the depth image (fsg.geometry)."""
    if plane is not None:
        return plane
    from .geometry import fit_table_plane

    try:
        return fit_table_plane(depth_m, intrinsics, max_points=max_points, iterations=iterations)
    except GeometryError as exc:
        raise PreprocessError(f"cannot find the table plane: {exc}", "depth") from None
