"""Online augmentation for grasp training: rotation, zoom and translation (random crop), then
photometric changes of the RGB image and small depth disturbances.

One similarity transform (2x3 matrix, pixel frame of the 300 x 300 input, x right, y down) is
applied to the RGB image, the depth image (metres), any extra per-pixel maps (e.g. true heights)
and to the corners of every grasp rectangle, so labels painted afterwards from the transformed
rectangles stay aligned with the image (and their angles rotate with it). Positive rotation
angles are counter-clockwise as the image is viewed (OpenCV convention), which is also the sense
of the grasp angle theta. Areas brought in from outside the image repeat the border (table).

The photometric step (`photometric`, after the geometry; labels untouched) stands for what no
generator draws exactly: a cell's camera colour response, table colour and light. RGB: per-channel
gain, brightness offset, contrast, gamma, a random channel order (so a table colour seen in
training under one hue also appears under others), sometimes grey, and pixel noise. Depth (metres
along the table normal, already filtered): Gaussian pixel noise of up to `depth_noise_m` and a
planar ramp of up to `plane_tilt_rad` about the view centre (a table-plane calibration error).

`erase_glass` (before the geometry, on samples with a glass mask; `TrainConfig.glass_erase_p`)
stands for clear glass that a depth camera does not see at all (an active-stereo camera's dots pass
through it to the table; other cameras return nothing there): the depth over the transparent
objects' pixels, grown by `GLASS_ERASE_GROW_PX`, is replaced by the surface inpainted from around it
(the table behind), so the network must find such glass from the colour image alone. With
`TrainConfig.glass_erase_see_through` a share of the erased samples sees the table through the
glass (active stereo): the patch also carries the sensor's depth texture, not a hole's smoothness.

`drop_rgb` (after the photometric step; `TrainConfig.rgb_drop_p`) is the other modality's dropout:
the colour image becomes one flat colour, its own mean, so the network also learns to find objects
from the depth alone (where the colour image says nothing, or misleads: an object the table's
colour, a busy table pattern).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import cv2
import numpy as np

from fsg.geometry import GraspRectangle
from fsg.preprocess import inpaint_depth

#: pixels the glass mask is grown by before erasing (its rim, flying pixels and filter bleed)
GLASS_ERASE_GROW_PX = 3


@dataclass(frozen=True)
class AugmentConfig:
    max_rotation_rad: float = math.pi  # uniform in [-max, max]
    zoom_range: tuple[float, float] = (0.9, 1.1)
    max_shift_px: float = 25.0
    photometric: bool = True
    gain_range: tuple[float, float] = (0.75, 1.25)  # per channel, x
    brightness_range: tuple[float, float] = (-25.0, 25.0)  # 0..255 levels, added
    contrast_range: tuple[float, float] = (0.7, 1.3)  # about the image mean
    gamma_range: tuple[float, float] = (0.75, 1.35)
    channel_shuffle_p: float = 0.3
    grey_p: float = 0.1
    rgb_noise_max: float = 6.0  # 0..255 levels, sigma drawn uniform in [0, max]
    depth_noise_m: float = 0.001  # sigma drawn uniform in [0, max]
    plane_tilt_rad: float = math.radians(0.75)  # ramp slope drawn uniform in [0, max], any direction
    ground_resolution_m: float = 0.0014  # metres per pixel of the ramp (the network view's)


def similarity_matrix(size: tuple[int, int], rotation_rad: float, zoom: float,
                      shift_px: tuple[float, float]) -> np.ndarray:
    """2x3 matrix: rotate by rotation_rad (CCW as viewed) and zoom about the image centre, then shift."""
    h, w = size
    M = cv2.getRotationMatrix2D(((w - 1) / 2.0, (h - 1) / 2.0), math.degrees(rotation_rad), zoom)
    M[:, 2] += np.asarray(shift_px, dtype=np.float64)
    return M


def transform_rectangles(rects: Sequence[GraspRectangle], M: np.ndarray) -> list[GraspRectangle]:
    out = []
    for r in rects:
        p = np.hstack([r.points, np.ones((4, 1))]) @ M.T
        out.append(GraspRectangle(p))
    return out


def warp(img: np.ndarray, M: np.ndarray, interpolation=cv2.INTER_LINEAR) -> np.ndarray:
    h, w = img.shape[:2]
    return cv2.warpAffine(img, M, (w, h), flags=interpolation, borderMode=cv2.BORDER_REPLICATE)


def apply_transform(M: np.ndarray, rgb: np.ndarray | None, depth: np.ndarray,
                    rects: Sequence[GraspRectangle], extra_maps: Sequence[np.ndarray] = ()):
    """Warp rgb (H, W, 3 uint8 or None), depth (H, W metres), extra maps, and rectangles with M."""
    rgb_t = warp(rgb, M) if rgb is not None else None
    depth_t = warp(np.asarray(depth, np.float32), M)
    extra_t = [warp(np.asarray(m, np.float32), M, cv2.INTER_NEAREST) for m in extra_maps]
    return rgb_t, depth_t, transform_rectangles(rects, M), extra_t


def random_transform(rng: np.random.Generator, size: tuple[int, int],
                     cfg: AugmentConfig = AugmentConfig()) -> np.ndarray:
    rot = float(rng.uniform(-cfg.max_rotation_rad, cfg.max_rotation_rad))
    zoom = float(rng.uniform(*cfg.zoom_range))
    shift = tuple(float(s) for s in rng.uniform(-cfg.max_shift_px, cfg.max_shift_px, size=2))
    return similarity_matrix(size, rot, zoom, shift)


def photometric(rng: np.random.Generator, rgb: np.ndarray | None, depth: np.ndarray,
                cfg: AugmentConfig = AugmentConfig()) -> tuple[np.ndarray | None, np.ndarray]:
    """Random colour / light / noise change of rgb (H, W, 3 uint8 or None) and a small depth
    disturbance of depth (H, W metres); returns new arrays (rgb uint8, depth float32)."""
    depth = np.asarray(depth, np.float32)
    h, w = depth.shape
    if rgb is not None:
        x = np.asarray(rgb, np.float32)
        if rng.random() < cfg.channel_shuffle_p:
            x = x[..., rng.permutation(3)]
        x = x * rng.uniform(*cfg.gain_range, size=3).astype(np.float32)
        m = float(x.mean())
        x = (x - m) * float(rng.uniform(*cfg.contrast_range)) + m + float(rng.uniform(*cfg.brightness_range))
        x = 255.0 * (np.clip(x, 0.0, 255.0) / 255.0) ** float(rng.uniform(*cfg.gamma_range))
        if rng.random() < cfg.grey_p:
            x = np.repeat(x @ np.array([0.299, 0.587, 0.114], np.float32), 3).reshape(h, w, 3)
        sigma = float(rng.uniform(0.0, cfg.rgb_noise_max))
        if sigma > 0:
            x = x + rng.normal(0.0, sigma, x.shape).astype(np.float32)
        rgb = np.clip(np.rint(x), 0, 255).astype(np.uint8)
    slope = math.tan(float(rng.uniform(0.0, cfg.plane_tilt_rad))) * cfg.ground_resolution_m  # m per px
    phi = float(rng.uniform(0.0, 2.0 * math.pi))
    yy, xx = np.mgrid[0:h, 0:w].astype(np.float32)
    ramp = slope * (math.cos(phi) * (xx - (w - 1) / 2.0) + math.sin(phi) * (yy - (h - 1) / 2.0))
    sigma_d = float(rng.uniform(0.0, cfg.depth_noise_m))
    depth = depth + ramp.astype(np.float32) + rng.normal(0.0, sigma_d, depth.shape).astype(np.float32)
    return rgb, depth


def augment(rng: np.random.Generator, rgb, depth, rects, extra_maps=(), cfg: AugmentConfig = AugmentConfig()):
    """Random rotation / zoom / shift of one sample, then (cfg.photometric) `photometric`;
    returns (rgb, depth, rects, extra_maps)."""
    M = random_transform(rng, np.shape(depth)[:2], cfg)
    rgb, depth, rects, extra_maps = apply_transform(M, rgb, depth, rects, extra_maps)
    if cfg.photometric:
        rgb, depth = photometric(rng, rgb, depth, cfg)
    return rgb, depth, rects, extra_maps


def erase_glass(depth: np.ndarray, glass_mask: np.ndarray, grow_px: int = GLASS_ERASE_GROW_PX,
                see_through_rng: np.random.Generator | None = None) -> np.ndarray:
    """depth (H, W metres, all valid) with the pixels of `glass_mask` (H, W bool) grown by
    `grow_px` replaced by the surface inpainted from around them (fsg.preprocess.inpaint_depth,
    the service's own filling): glass the depth camera does not see. Returns a new float32 array.

    see_through_rng given: the glass is seen through rather than missing (an active-stereo camera
    whose dots pass through it to the table): the patch also gets the sensor's own texture, the
    depth's residual about its smoothed self (`see_through_texture`) from a random shift of the
    image, so it reads as table rather than as a filled hole."""
    m = np.asarray(glass_mask, np.uint8)
    if grow_px > 0:
        m = cv2.dilate(m, cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * grow_px + 1, 2 * grow_px + 1)))
    out = np.array(depth, np.float32)
    if not m.any() or m.all():
        return out
    out[m > 0] = 0.0
    out = inpaint_depth(out)
    if see_through_rng is not None:
        tex = see_through_texture(np.asarray(depth, np.float32), m > 0)
        h, w = out.shape
        dy, dx = int(see_through_rng.integers(h // 4, 3 * h // 4)), int(see_through_rng.integers(w // 4, 3 * w // 4))
        tex = np.roll(tex, (dy, dx), axis=(0, 1))
        out[m > 0] += tex[m > 0]
    return out


#: Smoothing scale (px) and clip (robust sigmas) of `see_through_texture`.
SEE_THROUGH_SMOOTH_PX = 3.0
SEE_THROUGH_CLIP_SIGMA = 3.0


def see_through_texture(depth: np.ndarray, exclude: np.ndarray) -> np.ndarray:
    """The sensor's own depth texture (H, W metres): depth minus its Gaussian-smoothed self
    (SEE_THROUGH_SMOOTH_PX), clipped to SEE_THROUGH_CLIP_SIGMA robust sigmas (1.4826 x the median
    absolute residual off `exclude`) so object edges do not carry over; 0 on `exclude` (H, W bool)."""
    res = depth - cv2.GaussianBlur(depth, (0, 0), SEE_THROUGH_SMOOTH_PX)
    keep = ~np.asarray(exclude, bool)
    sigma = 1.4826 * float(np.median(np.abs(res[keep]))) if keep.any() else 0.0
    res = np.clip(res, -SEE_THROUGH_CLIP_SIGMA * sigma, SEE_THROUGH_CLIP_SIGMA * sigma)
    res[~keep] = 0.0
    return res.astype(np.float32)


def drop_rgb(rgb: np.ndarray) -> np.ndarray:
    """rgb (H, W, 3 uint8) as one flat colour, its mean: no colour information left."""
    mean = np.rint(np.asarray(rgb, np.float32).reshape(-1, 3).mean(axis=0))
    return np.broadcast_to(mean.astype(np.uint8), rgb.shape).copy()
