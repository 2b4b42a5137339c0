"""Fuzzy-depth sensor model of a D435-class active-stereo camera.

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
depth is the true depth. The colour image is fsg.sim.rgb_compositing's (independent of the
sensor mode: the ablation changes depth only).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, replace

import cv2
import numpy as np

from ..geometry import CameraIntrinsics
from .sensor_fields import blob_mask, erf_approx, mask_box, optical_classes, smooth_noise, surface_normals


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
    classes = optical_classes(materials_by_body)
    if table_depth is None:
        table_depth = _background_depth(z0, seg, classes)
    z = _low_relief(z0, cfg)
    invalid = _material_artefacts(z, z0, seg, classes, table_depth, k, cfg, rng)
    z_apparent = z.copy()
    z = _depth_noise(z, cfg, rng)
    z, dropped = _edge_artefacts(z, z_apparent, invalid, cfg, rng)
    invalid |= dropped
    if cfg.stereo_shadow:
        invalid |= _stereo_shadow(z0, k, cfg)
    z = _quantise(z, k, cfg)
    invalid |= (z < cfg.min_depth_m) | (z > cfg.max_depth_m) | ~np.isfinite(z)
    z = np.where(invalid, 0.0, z)
    return z.astype(np.float32)


def _background_depth(z0: np.ndarray, seg: np.ndarray, classes: dict) -> np.ndarray:
    """The depth (H, W) m seen through transparent bodies when none is given: the median of the
    pixels of no listed body (of all pixels when every pixel is a body's)."""
    bg = ~np.isin(seg, list(classes))
    return np.full_like(z0, float(np.median(z0[bg])) if bg.any() else float(np.median(z0)))


def _low_relief(z0: np.ndarray, cfg: SensorConfig) -> np.ndarray:
    """Step 1, low relief: where the depth range within `relief_window_px` is below `relief_delta_m`,
    the matching window's mean (flat objects blend into the table); float32 m."""
    win = int(cfg.relief_window_px) | 1
    kern = cv2.getStructuringElement(cv2.MORPH_RECT, (win, win))
    zmax = cv2.dilate(z0, kern)
    zmin = cv2.erode(z0, kern)
    low = (zmax - zmin) < cfg.relief_delta_m
    zs = cv2.blur(z0, (win, win))
    return np.where(low, zs, z0).astype(np.float32)


def _material_artefacts(z: np.ndarray, z0: np.ndarray, seg: np.ndarray, classes: dict, table_depth: np.ndarray,
                        k: CameraIntrinsics, cfg: SensorConfig, rng: np.random.Generator) -> np.ndarray:
    """Step 2, materials: writes the apparent depth (m) of transparent and specular bodies into z (in
    place; z0 the true depth) and returns the pixels (H, W) bool they lose."""
    H, W = z.shape
    invalid = np.zeros((H, W), bool)
    for b, opt in classes.items():
        if opt == "diffuse":
            continue
        m_full = seg == b
        box = mask_box(m_full, 4, (H, W))
        if box is None:
            continue
        y0, y1, x0, x1 = box
        m = m_full[y0:y1, x0:x1]
        zc = z[y0:y1, x0:x1]
        zt = z0[y0:y1, x0:x1]
        if opt == "transparent":
            inv = _transparent_depth(zc, zt, m, table_depth[y0:y1, x0:x1], cfg, rng)
        else:  # specular
            inv = _specular_depth(zc, zt, m, (x0, y0), k, cfg, rng)
        invalid[y0:y1, x0:x1] |= inv
    return invalid


def _transparent_depth(zc: np.ndarray, zt: np.ndarray, m: np.ndarray, back: np.ndarray, cfg: SensorConfig,
                       rng: np.random.Generator) -> np.ndarray:
    """A transparent body in a crop: its pixels m of zc (in place) report the background `back` (m)
    with refraction offsets near the silhouette and rare returns of the true surface zt; returns
    its blob-shaped holes (crop-sized bool)."""
    shape = m.shape
    dist = cv2.distanceTransform(m.astype(np.uint8), cv2.DIST_L2, 3)
    band = np.clip(1.0 - dist / cfg.transparent_edge_band_px, 0.0, 1.0)
    refr = cfg.transparent_refraction_m * band * (np.abs(smooth_noise(shape, cfg.hole_scale_px, rng)) * 0.6 + 0.2)
    out = back + refr
    surf = rng.uniform(size=shape) < cfg.transparent_surface
    out = np.where(surf, zt, out)
    hole = blob_mask(shape, cfg.transparent_hole, cfg.hole_scale_px, rng)
    zc[m] = out[m]
    return hole & m


def _specular_depth(zc: np.ndarray, zt: np.ndarray, m: np.ndarray, origin: tuple[int, int], k: CameraIntrinsics,
                    cfg: SensorConfig, rng: np.random.Generator) -> np.ndarray:
    """A specular body in a crop whose top-left pixel is origin (x0, y0): blob-shaped losses, mostly
    where the surface tilts away (the pattern reflects away) or faces the camera (saturation), and
    wrong-depth spikes written into zc (in place, m); returns the lost pixels (crop-sized bool)."""
    x0, y0 = origin
    shape = m.shape
    n = surface_normals(zt, k, x0, y0)
    vv, uu = np.mgrid[y0:y0 + shape[0], x0:x0 + shape[1]].astype(np.float32)
    ray = np.stack([(uu - k.cx) / k.fx, (vv - k.cy) / k.fy, np.ones_like(uu)], axis=-1)
    ray /= np.linalg.norm(ray, axis=-1, keepdims=True)
    cosang = np.clip(-(n * ray).sum(-1), -1, 1)
    facing = cosang > np.cos(np.radians(cfg.specular_facing_deg))
    p_miss = np.where(facing, cfg.specular_saturation, cfg.specular_tilted_missing)
    field = smooth_noise(shape, cfg.hole_scale_px, rng)
    # blob-shaped holes: threshold a smooth field at the per-pixel probability
    u = 0.5 * (1 + erf_approx(field / np.sqrt(2)))
    inv = (u < p_miss) & m
    spike = blob_mask(shape, cfg.specular_spike, cfg.hole_scale_px, rng) & m & ~inv
    lo, hi = cfg.specular_spike_m
    off = rng.uniform(lo, hi, size=shape).astype(np.float32)
    sign = np.where(rng.uniform(size=shape) < cfg.specular_spike_closer, -1.0, 1.0)
    # a spike blob shares one offset: take the offset of a smoothed field
    off = cv2.blur(off * sign, (7, 7)) * 2.0
    zc[spike] = zt[spike] + off[spike]
    return inv


def _depth_noise(z: np.ndarray, cfg: SensorConfig, rng: np.random.Generator) -> np.ndarray:
    """Step 3, noise: per-pixel noise plus a spatially correlated bias, both scaling with z^2 (m)."""
    H, W = z.shape
    z2 = z * z
    z = z + cfg.sigma_1m * z2 * rng.standard_normal((H, W), dtype=np.float32)
    return z + cfg.bias_sigma_1m * z2 * smooth_noise((H, W), cfg.bias_scale_px, rng)


def _edge_artefacts(z: np.ndarray, z_apparent: np.ndarray, invalid: np.ndarray, cfg: SensorConfig,
                    rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """Step 4, depth edges of the apparent geometry (what the matcher sees; `invalid` pixels count as
    far): dropouts and flying pixels, mostly on the far side of an edge (the matching window
    straddles the nearer surface). Returns (z with the flying pixels, m; the dropouts (H, W) bool)."""
    H, W = z.shape
    za = np.where(invalid, np.float32(cfg.max_depth_m), z_apparent)
    emax = cv2.dilate(za, np.ones((3, 3), np.uint8))
    emin = cv2.erode(za, np.ones((3, 3), np.uint8))
    far_side = (za - emin) > cfg.edge_jump_m
    near_side = ((emax - za) > cfg.edge_jump_m) & ~far_side
    r = rng.uniform(size=(H, W))
    p_drop = np.where(far_side, cfg.edge_dropout, cfg.edge_dropout * cfg.edge_near_side)
    p_fly = np.where(far_side, cfg.edge_flying, cfg.edge_flying * cfg.edge_near_side)
    edge = far_side | near_side
    dropped = edge & (r < p_drop)
    fly = edge & (r >= p_drop) & (r < p_drop + p_fly) & ~(invalid | dropped)
    t = rng.uniform(size=(H, W)).astype(np.float32)
    # a flying pixel lies between this surface and the far one behind it (never nearer than both)
    z = np.where(fly, za + t * (np.maximum(emax, za) - za) * np.where(far_side, 0.0, 1.0)
                 + t * (emin - za) * np.where(far_side, 1.0, 0.0), z)
    return z, dropped


def _stereo_shadow(z0: np.ndarray, k: CameraIntrinsics, cfg: SensorConfig) -> np.ndarray:
    """Step 5, stereo shadow: pixels (H, W) bool that the right imager cannot see, pixel u hidden by a
    nearer pixel u + j (disparities from the true depth z0, m)."""
    H, W = z0.shape
    disp = (k.fx * cfg.baseline_m) / np.maximum(z0, 1e-3)
    maxj = int(np.ceil(float(disp.max() - disp.min()))) + 1
    shadow = np.zeros((H, W), bool)
    for j in range(1, min(maxj, 40) + 1):
        shadow[:, :-j] |= (disp[:, j:] - disp[:, :-j]) > j
    return shadow


def _quantise(z: np.ndarray, k: CameraIntrinsics, cfg: SensorConfig) -> np.ndarray:
    """Step 6, quantisation: disparity sub-pixel steps, then depth units (m)."""
    fb = k.fx * cfg.baseline_m
    if cfg.disparity_subpixel > 0:
        d = fb / np.maximum(z, 1e-3)
        d = np.round(d / cfg.disparity_subpixel) * cfg.disparity_subpixel
        z = fb / np.maximum(d, 1e-6)
    if cfg.depth_unit_m > 0:
        z = np.round(z / cfg.depth_unit_m) * cfg.depth_unit_m
    return z
