"""Pixel fields that the fuzzy-depth model (fsg.sim.sensor), the RGB compositing and the table
patterns share: smooth Gaussian noise and blob masks (pixels), surface normals of a depth image
(camera frame), the box of a mask and each body's optical class."""

from __future__ import annotations

import cv2
import numpy as np

from ..geometry import CameraIntrinsics
from .objects import optical_class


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


def mask_box(mask: np.ndarray, pad: int, shape) -> tuple[int, int, int, int] | None:
    """(y0, y1, x0, x1) of the mask's pixels grown by `pad` px and cut to `shape`; None when empty."""
    ys, xs = np.nonzero(mask)
    if len(ys) == 0:
        return None
    return (max(0, ys.min() - pad), min(shape[0], ys.max() + pad + 1),
            max(0, xs.min() - pad), min(shape[1], xs.max() + pad + 1))


def optical_classes(materials_by_body: dict) -> dict[int, str]:
    """Body id -> optical class ("transparent", "specular", "diffuse") of its material."""
    out = {}
    for b, m in materials_by_body.items():
        out[int(b)] = optical_class(m)
    return out


def erf_approx(x: np.ndarray) -> np.ndarray:
    """Vectorised erf (Abramowitz-Stegun 7.1.26, |error| < 1.5e-7)."""
    s = np.sign(x)
    a = np.abs(x)
    t = 1.0 / (1.0 + 0.3275911 * a)
    y = 1.0 - (((((1.061405429 * t - 1.453152027) * t) + 1.421413741) * t - 0.284496736) * t + 0.254829592) * t * np.exp(-a * a)
    return s * y
