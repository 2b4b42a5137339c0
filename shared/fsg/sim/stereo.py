"""Physically based depth (beyond the parametric model): an active IR stereo pair + SGBM.

As in DREDS-style simulation, the depth comes out of a stereo matcher run on rendered infrared
images, so its failures follow from the physics of the setup instead of from probabilities:

- a fixed random dot pattern is projected from the left (reference) imager's centre, so in the
  left image the dots sit at fixed pixels; the right imager (baseline `baseline_m` along the
  optical x axis) is rendered separately and sees each dot where the surface it lands on is;
- diffuse surfaces reflect the dots (albedo from the rendered colour), transparent ones let them
  through to the surface behind (the table: the matcher finds the background; the randomised
  world also draws a Fresnel share returned by the glass and a refraction shift at its rim,
  `ir_glass_reflect`, `ir_refraction_px`, 0 by default), specular ones
  reflect them away except where the surface faces the camera (saturated, textureless patches);
- OpenCV semi-global block matching (`cv2.StereoSGBM`) with a uniqueness check and speckle
  filtering gives the disparity d; depth = f * b / d, quantised to 1 mm, 0 where no match.

Occlusions, matching-window smoothing of thin (flat) objects, edge fattening and holes on
textureless metal all emerge from the matcher. `SimWorld(sensor="stereo")` uses it; it costs a
second render and a SGBM pass (about 150 ms more per frame than the parametric model).
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

import cv2
import numpy as np

from ..geometry import CameraIntrinsics
from .objects import optical_class
from .sensor_fields import surface_normals


@dataclass(frozen=True)
class StereoConfig:
    """Parameters of the IR stereo pair and the matcher (metres, pixels, 0..1 intensities)."""

    baseline_m: float = 0.050  # D435: 50 mm
    dot_density: float = 0.15  # dots per pixel
    dot_sigma_px: float = 0.9  # dot radius (Gaussian sigma)
    dot_intensity: float = 0.9  # dot brightness on a white diffuse surface
    ambient: float = 0.25  # ambient IR (the scene's texture, from the colour image)
    specular_dot_gain: float = 0.05  # dots returned by a tilted mirror-like surface
    specular_facing_deg: float = 10.0  # facing the camera: saturated highlight
    noise_sigma: float = 0.01  # IR image noise (0..1 intensity)
    min_disparity: int = 16  # matcher search range: 16..16+num_disparities px
    num_disparities: int = 48
    block_size: int = 7
    uniqueness: int = 10
    speckle_window: int = 60
    speckle_range: int = 2
    depth_unit_m: float = 0.001
    refine_iterations: int = 3  # Lucas-Kanade sub-pixel refinement (removes SGBM pixel locking)
    refine_window: int = 9
    pattern_seed: int = 435  # the projector's pattern is a property of the device: fixed
    # glass in the IR (0: the dots pass straight through to the table, the layout's default)
    ir_glass_reflect: float = 0.0  # share of the dots the glass surface returns head-on (Schlick to 1 grazing)
    ir_refraction_px: float = 0.0  # displacement of the dots seen through glass at its silhouette


SUPERSAMPLE = 4


@functools.lru_cache(maxsize=10)  # 20-26 MB each: 3 image sizes x 3 densities of the random world
def dot_pattern(h: int, w: int, density: float, sigma: float, seed: int) -> np.ndarray:
    """The projector's dot pattern seen from its centre, supersampled SUPERSAMPLE x (float32, 0..1).

    Dots sit at continuous positions; sampling this image at (u, v) * SUPERSAMPLE gives the
    pattern at sub-pixel precision in both views (no interpolation blur between them)."""
    s = SUPERSAMPLE
    rng = np.random.default_rng(seed)
    img = (rng.uniform(size=(h * s, w * s)) < density / (s * s)).astype(np.float32)
    img = cv2.GaussianBlur(img, (0, 0), sigma * s)
    return img / max(float(img.max()), 1e-6)


def _sample_pattern(pat: np.ndarray, u: np.ndarray, v: np.ndarray) -> np.ndarray:
    s = SUPERSAMPLE
    return cv2.remap(pat, (u * s + (s - 1) / 2).astype(np.float32), (v * s + (s - 1) / 2).astype(np.float32),
                     cv2.INTER_LINEAR, borderValue=0)


def _luminance(rgb: np.ndarray) -> np.ndarray:
    return (rgb.astype(np.float32) @ np.array([0.299, 0.587, 0.114], np.float32)) / 255.0


def ir_pair(rgb: np.ndarray, depth_left: np.ndarray, seg_left: np.ndarray, depth_right: np.ndarray,
            seg_right: np.ndarray, materials_by_body: dict, intrinsics: CameraIntrinsics,
            table_depth: np.ndarray, rng: np.random.Generator, cfg: StereoConfig | None = None):
    """Left and right IR images (uint8) of the scene; depths are true depths of each view (m)."""
    cfg = cfg or StereoConfig()
    k = intrinsics
    H, W = depth_left.shape
    pat = dot_pattern(H, W, cfg.dot_density, cfg.dot_sigma_px, cfg.pattern_seed)
    lum = _luminance(rgb)
    classes = {int(b): optical_class(m) for b, m in materials_by_body.items()}

    def gains(depth, seg):
        """Per-pixel dot gain of a view (1: diffuse) and the saturated (flat white) pixels."""
        g = np.ones((H, W), np.float32)
        sat = np.zeros((H, W), bool)
        for b, opt in classes.items():
            m = seg == b
            if not m.any() or opt != "specular":
                continue
            n = surface_normals(depth, k)
            vv_, uu_ = np.mgrid[0:H, 0:W].astype(np.float32)
            ray = np.stack([(uu_ - k.cx) / k.fx, (vv_ - k.cy) / k.fy, np.ones_like(uu_)], -1)
            ray /= np.linalg.norm(ray, axis=-1, keepdims=True)
            facing = -(n * ray).sum(-1) > np.cos(np.radians(cfg.specular_facing_deg))
            g[m] = cfg.specular_dot_gain
            sat |= m & facing
        return g, sat

    vv, uu = np.mgrid[0:H, 0:W].astype(np.float32)
    # left view: the dots sit at their own pixels; transparent surfaces pass them to the table
    gl, satl = gains(depth_left, seg_left)
    left = cfg.ambient * lum + cfg.dot_intensity * _sample_pattern(pat, uu, vv) * gl * np.clip(0.4 + lum, 0, 1.2)
    left[satl] = 1.0

    # right view: each pixel's (dot-carrying) surface point, projected into the projector (left)
    zr = depth_right.astype(np.float32).copy()
    transp_r = np.isin(seg_right, [b for b, o in classes.items() if o == "transparent"])
    # the table behind a transparent pixel of the right view (same plane, right camera ray)
    zr[transp_r] = table_depth[transp_r]
    xl = (uu - k.cx) * zr / k.fx + cfg.baseline_m  # right camera x -> left camera x
    u_l = (k.fx * xl / zr + k.cx).astype(np.float32)
    v_l = vv
    glass = (cfg.ir_glass_reflect > 0 or cfg.ir_refraction_px > 0) and transp_r.any()
    if glass:
        n_r = surface_normals(depth_right.astype(np.float32), k)
        if cfg.ir_refraction_px > 0:  # the table seen through the glass is displaced near its rim
            dist = cv2.distanceTransform(transp_r.astype(np.uint8), cv2.DIST_L2, 3)
            shift = np.where(transp_r, cfg.ir_refraction_px * np.clip(1.0 - dist / 8.0, 0, 1), 0).astype(np.float32)
            u_l = (u_l + n_r[..., 0] * shift).astype(np.float32)
            v_l = (v_l + n_r[..., 1] * shift).astype(np.float32)
    pat_r = _sample_pattern(pat, u_l, v_l)
    if glass and cfg.ir_glass_reflect > 0:  # the glass surface itself returns some dots (Fresnel)
        zs = np.where(depth_right > 0, depth_right, zr).astype(np.float32)
        u_s = (k.fx * ((uu - k.cx) * zs / k.fx + cfg.baseline_m) / zs + k.cx).astype(np.float32)
        r0 = cfg.ir_glass_reflect
        r = r0 + (1.0 - r0) * (1.0 - np.clip(np.abs(n_r[..., 2]), 0, 1)) ** 5
        pat_r = np.where(transp_r, (1 - r) * pat_r + r * _sample_pattern(pat, u_s, vv), pat_r).astype(np.float32)
    lum_r = cv2.remap(lum, u_l, v_l, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
    gr, satr = gains(depth_right, seg_right)
    right = cfg.ambient * lum_r + cfg.dot_intensity * pat_r * gr * np.clip(0.4 + lum_r, 0, 1.2)
    right[satr] = 1.0

    def to_u8(img):
        img = img + rng.standard_normal(img.shape, dtype=np.float32) * np.float32(cfg.noise_sigma)
        return np.clip(img * 255.0, 0, 255).astype(np.uint8)

    return to_u8(left), to_u8(right)


def sgbm_depth(left: np.ndarray, right: np.ndarray, intrinsics: CameraIntrinsics,
               cfg: StereoConfig | None = None) -> np.ndarray:
    """Depth (float32 m, 0 = no match) of the left view from a rectified IR pair."""
    cfg = cfg or StereoConfig()
    bs = cfg.block_size
    m = cv2.StereoSGBM_create(minDisparity=cfg.min_disparity, numDisparities=cfg.num_disparities, blockSize=bs,
                              P1=8 * bs * bs, P2=32 * bs * bs, uniquenessRatio=cfg.uniqueness,
                              speckleWindowSize=cfg.speckle_window, speckleRange=cfg.speckle_range,
                              disp12MaxDiff=1, mode=cv2.STEREO_SGBM_MODE_SGBM)
    disp = m.compute(left, right).astype(np.float32) / 16.0
    valid = disp > cfg.min_disparity
    if cfg.refine_iterations > 0:
        disp = refine_disparity(left, right, np.where(valid, disp, 0.0), valid, cfg)
        valid &= disp > cfg.min_disparity
    z = np.where(valid, intrinsics.fx * cfg.baseline_m / np.maximum(disp, 1e-3), 0.0)
    if cfg.depth_unit_m > 0:
        z = np.round(z / cfg.depth_unit_m) * cfg.depth_unit_m
    return z.astype(np.float32)


def refine_disparity(left: np.ndarray, right: np.ndarray, disp: np.ndarray, valid: np.ndarray,
                     cfg: StereoConfig) -> np.ndarray:
    """Sub-pixel disparity by 1-D Lucas-Kanade on a window (what a D435's 1/32 px estimator does).

    SGBM's parabola fit is biased towards integer disparities (pixel locking, about +-0.3 px, i.e.
    +-1 cm at 1 m here); a few Gauss-Newton steps on the window's photometric error remove it."""
    L = left.astype(np.float32)
    R = right.astype(np.float32)
    H, W = L.shape
    uu = np.tile(np.arange(W, dtype=np.float32), (H, 1))
    vv = np.repeat(np.arange(H, dtype=np.float32)[:, None], W, axis=1)
    d = disp.astype(np.float32).copy()
    win = (cfg.refine_window, cfg.refine_window)
    gx_full = cv2.Sobel(R, cv2.CV_32F, 1, 0, ksize=3) / 8.0
    for _ in range(cfg.refine_iterations):
        mapx = uu - d
        Rw = cv2.remap(R, mapx, vv, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
        gx = cv2.remap(gx_full, mapx, vv, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
        num = cv2.boxFilter(gx * (L - Rw), -1, win, normalize=False)
        den = cv2.boxFilter(gx * gx, -1, win, normalize=False)
        step = np.where(den > 1e-3, -num / np.maximum(den, 1e-3), 0.0)
        d = np.where(valid, d + np.clip(step, -0.5, 0.5), d).astype(np.float32)
    return d
