"""The colour image of the simulated camera: PyBullet's TinyRenderer has no transparency or
reflections, so `composite_rgb` replaces the rendered table by a textured one (`table_texture`),
draws transparent objects as the (refracted) background with a faint tint, dark / bright rims and
highlights, and specular ones as tinted reflections of a studio environment with sharp highlights;
then adds vignetting and pixel noise. Independent of the depth sensor mode (the ablation changes
depth only). Images: (H, W, 3), uint8 or float32 0..1; depth in metres; normals in the camera frame.
"""

from __future__ import annotations

import functools

import cv2
import numpy as np

from ..geometry import CameraIntrinsics
from .sensor import SensorConfig
from .sensor_fields import mask_box, optical_classes, smooth_noise, surface_normals
from .table_patterns import apply_pattern


def table_texture(shape, rgb, seed: int, kind: str | None = None, pattern: str | None = None) -> np.ndarray:
    """A procedural table-top image (H, W, 3) float32 in 0..1: base colour, grain and blotches;
    kind "green_mat" adds a cutting mat's grid lines, "red_checker" a printed checker pattern
    (the out-of-distribution table), others (wood, grey, ...) streaks half of the time.
    pattern (fsg.sim.table_patterns.TABLE_PATTERNS, the randomised world's draw) is painted on
    top, from a generator of its own so the base texture of a seed is unchanged."""
    if pattern is not None:
        base = table_texture(shape, rgb, seed, kind)
        return np.clip(apply_pattern(base, pattern, np.random.default_rng([seed, 6])), 0.0, 1.0).astype(np.float32)
    rng = np.random.default_rng(seed)
    h, w = int(shape[0]), int(shape[1])
    base = np.asarray(rgb, np.float32)
    grain = smooth_noise((h, w), 3.0, rng) * 0.025
    blot = smooth_noise((h, w), 50.0, rng) * 0.05
    if rng.uniform() < 0.5 and kind not in ("green_mat", "red_checker"):  # wood-like streaks along x
        streak = cv2.resize(rng.standard_normal((h // 2 + 1, 1)).astype(np.float32), (w, h),
                            interpolation=cv2.INTER_LINEAR) * 0.04
    else:
        streak = np.zeros((h, w), np.float32)
    lum = 1.0 + grain + blot + streak
    img = base[None, None, :] * lum[..., None]
    vv, uu = np.mgrid[0:h, 0:w]
    if kind == "green_mat":
        step = int(rng.integers(18, 40))
        lines = ((uu % step) < 1) | ((vv % step) < 1)
        img[lines] = img[lines] * 0.4 + 0.55
    elif kind == "red_checker":
        step = int(rng.integers(24, 60))
        light = ((uu // step + vv // step) % 2) == 0
        img[light] = img[light] * 0.25 + 0.7
    return np.clip(img, 0.0, 1.0).astype(np.float32)


def _env_light(r: np.ndarray, seed: int) -> np.ndarray:
    """Studio environment seen along reflected directions r (..., 3, camera frame): intensity 0..~1.5."""
    rng = np.random.default_rng(seed)
    val = 0.18 + 0.12 * (-r[..., 2] if r.shape[-1] == 3 else 0)
    for _ in range(3):
        c = rng.normal(0, 0.45, 2)
        wdt = rng.uniform(0.08, 0.25)
        d2 = (r[..., 0] - c[0]) ** 2 + (r[..., 1] - c[1]) ** 2
        val = val + rng.uniform(0.6, 1.2) * np.exp(-d2 / (2 * wdt * wdt))
    return val


def composite_rgb(rgb: np.ndarray, depth_ideal: np.ndarray, seg: np.ndarray, materials_by_body: dict,
                  intrinsics: CameraIntrinsics, rng: np.random.Generator, table_id: int | None = None,
                  table_image: np.ndarray | None = None, cfg: SensorConfig | None = None,
                  tints: dict | None = None) -> np.ndarray:
    """Composite the rendered RGB (uint8 H x W x 3) with the materials' appearance; returns uint8.

    table_image: background (H, W, 3) float 0..1 used for the table and seen through transparent
    bodies; tints: body id -> rgba of the body (transparent tint / metal colour).
    """
    cfg = cfg or SensorConfig()
    H, W = seg.shape
    img = rgb.astype(np.float32) / 255.0
    if table_image is not None and table_id is not None:
        tm = seg == table_id
        img[tm] = table_image[tm]
    bg = table_image if table_image is not None else img.copy()
    classes = optical_classes(materials_by_body)
    light = np.array([0.3, -0.2, -1.0], np.float32)
    light /= np.linalg.norm(light)
    for b, opt in classes.items():
        if opt == "diffuse":
            continue
        m_full = seg == b
        box = mask_box(m_full, 3, (H, W))
        if box is None:
            continue
        y0, y1, x0, x1 = box
        m = m_full[y0:y1, x0:x1]
        n = surface_normals(depth_ideal[y0:y1, x0:x1], intrinsics, x0, y0)
        vv, uu = np.mgrid[y0:y1, x0:x1].astype(np.float32)
        ray = np.stack([(uu - intrinsics.cx) / intrinsics.fx, (vv - intrinsics.cy) / intrinsics.fy,
                        np.ones_like(uu)], axis=-1)
        ray /= np.linalg.norm(ray, axis=-1, keepdims=True)
        half = -light[None, None, :] - ray
        half /= np.linalg.norm(half, axis=-1, keepdims=True)
        spec = np.clip(-(n * half).sum(-1), 0, 1)
        tint = np.asarray((tints or {}).get(b, (0.85, 0.9, 0.9, 0.2))[:3], np.float32)
        crop = img[y0:y1, x0:x1]
        if opt == "transparent":
            dist = cv2.distanceTransform(m.astype(np.uint8), cv2.DIST_L2, 3)
            band = np.clip(1.0 - dist / cfg.transparent_band_px, 0, 1)
            # refraction: sample the background displaced along the normal near the silhouette
            disp = cfg.transparent_refraction_px * band
            mapx = (uu + n[..., 0] * disp * 3 - 0 * x0).astype(np.float32)
            mapy = (vv + n[..., 1] * disp * 3).astype(np.float32)
            refr = cv2.remap(bg, mapx, mapy, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REFLECT)
            a = cfg.transparent_alpha
            col = refr * (1 - a + a * tint[None, None, :]) * (0.97 - 0.25 * band[..., None] ** 2)
            col = col + cfg.transparent_rim * band[..., None] ** 3  # bright rim (Fresnel)
            col = col + 0.9 * (spec ** 80)[..., None]
            crop[m] = col[m]
        else:
            refl = ray - 2 * (ray * n).sum(-1, keepdims=True) * n
            env = _env_light(refl, int(rng.integers(2**31)))
            base = crop * 0.25
            col = base + tint[None, None, :] * env[..., None] * 0.75 + 1.2 * (spec ** 120)[..., None]
            crop[m] = col[m]
        img[y0:y1, x0:x1] = crop
    # camera: vignetting, global gain, pixel noise
    img *= _vignette(H, W)[..., None] * np.float32(rng.uniform(0.9, 1.1) * 255.0)
    img += rng.standard_normal(img.shape, dtype=np.float32) * np.float32(cfg.rgb_noise_sigma)
    return np.clip(img, 0, 255).astype(np.uint8)


@functools.lru_cache(maxsize=4)
def _vignette(H: int, W: int) -> np.ndarray:
    vv, uu = np.mgrid[0:H, 0:W].astype(np.float32)
    r2 = ((uu - W / 2) / W) ** 2 + ((vv - H / 2) / H) ** 2
    return (1.0 - 0.25 * r2).astype(np.float32)
