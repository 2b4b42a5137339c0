"""Fuzzy-depth sensor model of a D435-class active-stereo camera, and the RGB compositing.

`fuzzy_depth` turns the true depth (metres along the optical axis), the segmentation and each
body's material into the depth such a camera reports (float32 metres, 0 = invalid), aligned to
the colour image. Effects, all parameters in `SensorConfig` (units in the field names):

- every surface: depth noise sigma(z) = sigma_1m * z^2 per pixel plus a spatially correlated
  bias (the slow "waviness" of stereo depth), disparity sub-pixel and 1 mm depth-unit
  quantisation, dropouts and flying pixels on depth edges, and the stereo shadow (pixels seen by
  the left imager but hidden from the right one lose depth, left of foreground edges);
- low relief (local depth range below `relief_delta_m` in a `relief_window_px` window) is smoothed
  like the matching window and the edge-preserving spatial filter do: flat objects (< 10 mm)
  blend into the table under the noise;
- transparent materials: most pixels report the background behind the surface (the table), with
  refraction offsets (mostly farther) near the silhouette, blob-shaped holes and rare isolated
  returns from the true surface;
- specular materials: where the surface tilts away (the projected pattern reflects away from the
  imagers) depth is mostly missing; where it faces the camera the highlight saturates (holes);
  some blobs report wrong depths (mirror images, mostly behind the surface: spikes).

`SensorConfig.ideal()` (or the scene's `sensor="ideal"`) turns every artefact off: the reported
depth is the true depth. RGB compositing is independent of the sensor mode (the ablation changes
depth only): `composite_rgb` replaces the rendered table by a textured one, draws transparent
objects as the (refracted) background with a faint tint, dark / bright rims and highlights
(PyBullet's TinyRenderer has no transparency), and specular ones as tinted reflections of a
studio environment with sharp highlights; then adds vignetting and pixel noise.
"""

from __future__ import annotations

import functools
from dataclasses import asdict, dataclass, replace

import cv2
import numpy as np

from ..geometry import CameraIntrinsics
from .objects import optical_class


@dataclass(frozen=True)
class SensorConfig:
    """All parameters of the fuzzy-depth model (metres, pixels, probabilities 0..1)."""

    # noise and quantisation (all surfaces)
    sigma_1m: float = 0.0015  # per-pixel depth noise at 1 m, scales with z^2
    bias_sigma_1m: float = 0.0010  # spatially correlated depth bias at 1 m (scales with z^2)
    bias_scale_px: float = 60.0  # correlation length of the bias field
    baseline_m: float = 0.050  # stereo baseline (D435: 50 mm)
    disparity_subpixel: float = 1.0 / 32.0  # disparity quantisation step (px)
    depth_unit_m: float = 0.001  # reported depth unit (D435 default 1 mm)
    min_depth_m: float = 0.20
    max_depth_m: float = 3.0
    # depth edges
    edge_jump_m: float = 0.008  # a neighbour differing by more than this marks a depth edge
    edge_dropout: float = 0.35  # probability an edge pixel is invalid
    edge_flying: float = 0.25  # probability an edge pixel mixes fore- and background depth
    edge_near_side: float = 0.10  # relative rate of both effects on the near side of an edge
    stereo_shadow: bool = True  # invalidate pixels hidden from the second imager
    # low relief (flat objects)
    relief_window_px: int = 15
    relief_delta_m: float = 0.008
    # transparent materials
    transparent_hole: float = 0.35  # share of object pixels in blob holes
    transparent_surface: float = 0.05  # isolated pixels reporting the true surface
    transparent_edge_band_px: float = 8.0  # refraction band inside the silhouette
    transparent_refraction_m: float = 0.03  # max refraction offset at the silhouette
    hole_scale_px: float = 5.0  # blob size of holes / spikes
    # specular materials
    specular_facing_deg: float = 12.0  # normal within this angle of the view ray: highlight
    specular_saturation: float = 0.60  # share of highlight pixels lost to saturation
    specular_tilted_missing: float = 0.80  # share of tilted pixels lost (pattern reflected away)
    specular_spike: float = 0.15  # share of remaining pixels with a wrong depth
    specular_spike_m: tuple[float, float] = (0.015, 0.12)  # spike offset range (mostly farther)
    specular_spike_closer: float = 0.25  # share of spikes closer than the surface
    # RGB
    rgb_noise_sigma: float = 2.0  # pixel noise (8-bit levels)
    transparent_alpha: float = 0.12  # how much of the object's own colour shows
    transparent_refraction_px: float = 6.0  # background displacement at the silhouette
    transparent_band_px: float = 6.0  # width of the refracting / bright rim inside the silhouette
    transparent_rim: float = 0.15  # brightness of that rim (Fresnel reflection of the room)
    enabled: bool = True

    @classmethod
    def ideal(cls) -> SensorConfig:
        return cls(enabled=False)

    def with_(self, **kw) -> SensorConfig:
        return replace(self, **kw)

    def to_dict(self) -> dict:
        return asdict(self)

    def sigma_at(self, z) -> np.ndarray:
        """Per-pixel noise sigma (m) at depth z (m)."""
        return self.sigma_1m * np.asarray(z, float) ** 2


def smooth_noise(shape, scale_px: float, rng: np.random.Generator) -> np.ndarray:
    """Zero-mean, unit-variance Gaussian random field with correlation length ~scale_px (float32)."""
    h, w = int(shape[0]), int(shape[1])
    gh, gw = max(2, int(np.ceil(h / scale_px)) + 2), max(2, int(np.ceil(w / scale_px)) + 2)
    g = rng.standard_normal((gh, gw)).astype(np.float32)
    f = cv2.resize(g, (w + 2 * int(scale_px), h + 2 * int(scale_px)), interpolation=cv2.INTER_CUBIC)
    o = int(scale_px)
    f = f[o:o + h, o:o + w]
    s = float(f.std())
    return (f - f.mean()) / (s if s > 1e-6 else 1.0)


def blob_mask(shape, fraction: float, scale_px: float, rng: np.random.Generator) -> np.ndarray:
    """Boolean mask of blobs covering about `fraction` of the area."""
    if fraction <= 0:
        return np.zeros(shape, bool)
    if fraction >= 1:
        return np.ones(shape, bool)
    f = smooth_noise(shape, scale_px, rng)
    thr = np.quantile(f, 1.0 - fraction) if f.size > 50 else 0.0
    return f > thr


def surface_normals(depth: np.ndarray, intrinsics: CameraIntrinsics, x0: int = 0, y0: int = 0) -> np.ndarray:
    """Unit normals (H, W, 3), camera frame, facing the camera, of a depth image (crop at x0, y0)."""
    h, w = depth.shape
    vv, uu = np.mgrid[y0:y0 + h, x0:x0 + w].astype(np.float32)
    z = depth.astype(np.float32)
    X = (uu - intrinsics.cx) * z / intrinsics.fx
    Y = (vv - intrinsics.cy) * z / intrinsics.fy
    P = np.stack([X, Y, z], axis=-1)
    du = np.gradient(P, axis=1)
    dv = np.gradient(P, axis=0)
    n = np.cross(du, dv)
    n /= np.linalg.norm(n, axis=-1, keepdims=True) + 1e-12
    flip = n[..., 2] > 0
    n[flip] *= -1
    return n


def _bbox(mask: np.ndarray, pad: int, shape) -> tuple[int, int, int, int] | None:
    ys, xs = np.nonzero(mask)
    if len(ys) == 0:
        return None
    return (max(0, ys.min() - pad), min(shape[0], ys.max() + pad + 1),
            max(0, xs.min() - pad), min(shape[1], xs.max() + pad + 1))


def _bodies_by_class(seg: np.ndarray, materials_by_body: dict) -> dict[int, str]:
    out = {}
    for b, m in materials_by_body.items():
        out[int(b)] = optical_class(m)
    return out


def fuzzy_depth(depth_ideal: np.ndarray, seg: np.ndarray, materials_by_body: dict, rng: np.random.Generator,
                cfg: SensorConfig | None = None, intrinsics: CameraIntrinsics | None = None,
                table_depth: np.ndarray | None = None) -> np.ndarray:
    """The depth a D435-class camera reports (float32 m, 0 = invalid); see the module docstring.

    depth_ideal: true depth (H, W) m; seg: body id per pixel; materials_by_body: body id ->
    material name or optical class; table_depth: depth (H, W) m of the background seen through
    transparent objects (default: the median of the non-object depth).
    """
    from ..geometry import D435_640x480

    cfg = cfg or SensorConfig()
    k = intrinsics or D435_640x480
    z0 = np.asarray(depth_ideal, dtype=np.float32)
    if z0.ndim != 2 or seg.shape != z0.shape:
        raise ValueError(f"depth_ideal {z0.shape} and seg {seg.shape} must be equal 2-D images")
    if not cfg.enabled:
        return z0.copy()
    H, W = z0.shape
    classes = _bodies_by_class(seg, materials_by_body)
    if table_depth is None:
        bg = ~np.isin(seg, list(classes))
        table_depth = np.full_like(z0, float(np.median(z0[bg])) if bg.any() else float(np.median(z0)))

    # 1) low relief: matching-window smoothing of small steps (flat objects blend in)
    win = int(cfg.relief_window_px) | 1
    kern = cv2.getStructuringElement(cv2.MORPH_RECT, (win, win))
    zmax = cv2.dilate(z0, kern)
    zmin = cv2.erode(z0, kern)
    low = (zmax - zmin) < cfg.relief_delta_m
    zs = cv2.blur(z0, (win, win))
    z = np.where(low, zs, z0).astype(np.float32)

    invalid = np.zeros((H, W), bool)

    # 2) materials
    for b, opt in classes.items():
        if opt == "diffuse":
            continue
        m_full = seg == b
        box = _bbox(m_full, 4, (H, W))
        if box is None:
            continue
        y0, y1, x0, x1 = box
        m = m_full[y0:y1, x0:x1]
        zc = z[y0:y1, x0:x1]
        zt = z0[y0:y1, x0:x1]
        shape = m.shape
        if opt == "transparent":
            dist = cv2.distanceTransform(m.astype(np.uint8), cv2.DIST_L2, 3)
            back = table_depth[y0:y1, x0:x1]
            band = np.clip(1.0 - dist / cfg.transparent_edge_band_px, 0.0, 1.0)
            refr = cfg.transparent_refraction_m * band * (np.abs(smooth_noise(shape, cfg.hole_scale_px, rng)) * 0.6 + 0.2)
            out = back + refr
            surf = rng.uniform(size=shape) < cfg.transparent_surface
            out = np.where(surf, zt, out)
            hole = blob_mask(shape, cfg.transparent_hole, cfg.hole_scale_px, rng)
            zc[m] = out[m]
            inv = hole & m
        else:  # specular
            n = surface_normals(zt, k, x0, y0)
            vv, uu = np.mgrid[y0:y1, x0:x1].astype(np.float32)
            ray = np.stack([(uu - k.cx) / k.fx, (vv - k.cy) / k.fy, np.ones_like(uu)], axis=-1)
            ray /= np.linalg.norm(ray, axis=-1, keepdims=True)
            cosang = np.clip(-(n * ray).sum(-1), -1, 1)
            facing = cosang > np.cos(np.radians(cfg.specular_facing_deg))
            p_miss = np.where(facing, cfg.specular_saturation, cfg.specular_tilted_missing)
            field = smooth_noise(shape, cfg.hole_scale_px, rng)
            # blob-shaped holes: threshold a smooth field at the per-pixel probability
            u = 0.5 * (1 + _erf_approx(field / np.sqrt(2)))
            inv = (u < p_miss) & m
            spike = blob_mask(shape, cfg.specular_spike, cfg.hole_scale_px, rng) & m & ~inv
            lo, hi = cfg.specular_spike_m
            off = rng.uniform(lo, hi, size=shape).astype(np.float32)
            sign = np.where(rng.uniform(size=shape) < cfg.specular_spike_closer, -1.0, 1.0)
            # a spike blob shares one offset: take the offset of a smoothed field
            off = cv2.blur(off * sign, (7, 7)) * 2.0
            zc[spike] = zt[spike] + off[spike]
        invalid[y0:y1, x0:x1] |= inv

    z_apparent = z.copy()
    # 3) noise: per pixel + correlated bias, both ~ z^2
    z2 = z * z
    z = z + cfg.sigma_1m * z2 * rng.standard_normal((H, W), dtype=np.float32)
    z = z + cfg.bias_sigma_1m * z2 * smooth_noise((H, W), cfg.bias_scale_px, rng)

    # 4) depth edges of the apparent geometry (what the matcher sees): dropouts and flying pixels,
    #    mostly on the far side of an edge (the matching window straddles the nearer surface)
    za = np.where(invalid, np.float32(cfg.max_depth_m), z_apparent)
    emax = cv2.dilate(za, np.ones((3, 3), np.uint8))
    emin = cv2.erode(za, np.ones((3, 3), np.uint8))
    far_side = (za - emin) > cfg.edge_jump_m
    near_side = ((emax - za) > cfg.edge_jump_m) & ~far_side
    r = rng.uniform(size=(H, W))
    p_drop = np.where(far_side, cfg.edge_dropout, cfg.edge_dropout * cfg.edge_near_side)
    p_fly = np.where(far_side, cfg.edge_flying, cfg.edge_flying * cfg.edge_near_side)
    edge = far_side | near_side
    invalid |= edge & (r < p_drop)
    fly = edge & (r >= p_drop) & (r < p_drop + p_fly) & ~invalid
    t = rng.uniform(size=(H, W)).astype(np.float32)
    # a flying pixel lies between this surface and the far one behind it (never nearer than both)
    z = np.where(fly, za + t * (np.maximum(emax, za) - za) * np.where(far_side, 0.0, 1.0)
                 + t * (emin - za) * np.where(far_side, 1.0, 0.0), z)

    # 5) stereo shadow: pixel u hidden from the right imager by a nearer pixel u + j
    if cfg.stereo_shadow:
        disp = (k.fx * cfg.baseline_m) / np.maximum(z0, 1e-3)
        maxj = int(np.ceil(float(disp.max() - disp.min()))) + 1
        shadow = np.zeros((H, W), bool)
        for j in range(1, min(maxj, 40) + 1):
            shadow[:, :-j] |= (disp[:, j:] - disp[:, :-j]) > j
        invalid |= shadow

    # 6) quantisation: disparity sub-pixel steps, then depth units
    fb = k.fx * cfg.baseline_m
    if cfg.disparity_subpixel > 0:
        d = fb / np.maximum(z, 1e-3)
        d = np.round(d / cfg.disparity_subpixel) * cfg.disparity_subpixel
        z = fb / np.maximum(d, 1e-6)
    if cfg.depth_unit_m > 0:
        z = np.round(z / cfg.depth_unit_m) * cfg.depth_unit_m
    invalid |= (z < cfg.min_depth_m) | (z > cfg.max_depth_m) | ~np.isfinite(z)
    z = np.where(invalid, 0.0, z)
    return z.astype(np.float32)


def _erf_approx(x: np.ndarray) -> np.ndarray:
    """Vectorised erf (Abramowitz-Stegun 7.1.26, |error| < 1.5e-7)."""
    s = np.sign(x)
    a = np.abs(x)
    t = 1.0 / (1.0 + 0.3275911 * a)
    y = 1.0 - (((((1.061405429 * t - 1.453152027) * t) + 1.421413741) * t - 0.284496736) * t + 0.254829592) * t * np.exp(-a * a)
    return s * y


# ----------------------------------------------------------------------------- RGB

def table_texture(shape, rgb, seed: int, kind: str | None = None, pattern: str | None = None) -> np.ndarray:
    """A procedural table-top image (H, W, 3) float32 in 0..1: base colour, grain and blotches;
    kind "green_mat" adds a cutting mat's grid lines, "red_checker" a printed checker pattern
    (the out-of-distribution table), others (wood, grey, ...) streaks half of the time.
    pattern (fsg.sim.table_patterns.TABLE_PATTERNS, the randomised world's draw) is painted on
    top, from a generator of its own so the base texture of a seed is unchanged."""
    if pattern is not None:
        from .table_patterns import apply_pattern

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
    classes = _bodies_by_class(seg, materials_by_body)
    light = np.array([0.3, -0.2, -1.0], np.float32)
    light /= np.linalg.norm(light)
    for b, opt in classes.items():
        if opt == "diffuse":
            continue
        m_full = seg == b
        box = _bbox(m_full, 3, (H, W))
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
