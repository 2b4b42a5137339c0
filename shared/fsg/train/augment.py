"""Online augmentation for grasp training: rotation, zoom and translation (random crop).

One similarity transform (2x3 matrix, pixel frame of the 300 x 300 input, x right, y down) is
applied to the RGB image, the depth image (metres), any extra per-pixel maps (e.g. true heights)
and to the corners of every grasp rectangle, so labels painted afterwards from the transformed
rectangles stay aligned with the image (and their angles rotate with it). Positive rotation
angles are counter-clockwise as the image is viewed (OpenCV convention), which is also the sense
of the grasp angle theta. Areas brought in from outside the image repeat the border (table).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import cv2
import numpy as np

from fsg.geometry import GraspRectangle


@dataclass(frozen=True)
class AugmentConfig:
    max_rotation_rad: float = math.pi  # uniform in [-max, max]
    zoom_range: tuple[float, float] = (0.9, 1.1)
    max_shift_px: float = 25.0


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


def augment(rng: np.random.Generator, rgb, depth, rects, extra_maps=(), cfg: AugmentConfig = AugmentConfig()):
    """Random rotation / zoom / shift of one sample; returns (rgb, depth, rects, extra_maps)."""
    M = random_transform(rng, np.shape(depth)[:2], cfg)
    return apply_transform(M, rgb, depth, rects, extra_maps)
