"""GG-CNN label painting: grasp rectangles -> per-pixel training maps.

For each grasp rectangle (pixel frame of the network input, x right, y down) the region that
is painted is the rectangle shrunk to 1/3 of its opening width (the centre third along the
closing line, full jaw length), as GG-CNN does. In that region:
  quality = 1,
  cos2 = cos(2 theta), sin2 = sin(2 theta)   (theta: closing-line angle, fsg.geometry convention),
  width  = clip(opening_px / width_scale_px, 0, 1),
  height = clip(h_m / height_scale_m, 0, 1)  (h_m: object height above the table, metres).
Outside every region all maps are 0. Later rectangles overwrite earlier ones where they overlap.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import cv2
import numpy as np

from fsg.geometry import GraspRectangle

MAP_NAMES = ("quality", "cos2", "sin2", "width", "height")
DEFAULT_WIDTH_SCALE_PX = 150.0
DEFAULT_HEIGHT_SCALE_M = 0.2


def compact_polygons(points: np.ndarray, fraction: float = 1.0 / 3.0) -> np.ndarray:
    """Corners (N, 4, 2) of N rectangles' corners `points` (N, 4, 2) each shrunk to `fraction` of
    its opening width about its centre."""
    p = np.asarray(points, np.float64)
    c = p.mean(axis=1)
    u = (p[:, 1] - p[:, 0]) / 2.0  # half the opening, along the closing line
    v = (p[:, 2] - p[:, 1]) / 2.0  # half the jaw length
    u = u * fraction
    return np.stack([c - u - v, c + u - v, c + u + v, c - u + v], axis=1)


def compact_polygon(rect: GraspRectangle, fraction: float = 1.0 / 3.0) -> np.ndarray:
    """Corners (4, 2) of `rect` shrunk to `fraction` of its opening width about its centre."""
    return compact_polygons(rect.points[None], fraction)[0]


def paint_labels(rects: Sequence[GraspRectangle], shape: tuple[int, int] = (300, 300), *,
                 heights_m: Sequence[float] | None = None, height_map_m: np.ndarray | None = None,
                 width_scale_px: float = DEFAULT_WIDTH_SCALE_PX,
                 height_scale_m: float = DEFAULT_HEIGHT_SCALE_M) -> dict[str, np.ndarray]:
    """Paint the GG-CNN maps (float32, `shape`) from grasp rectangles.

    heights_m: one height (metres above the table) per rectangle, painted constant in its region;
    else height_map_m: a (H, W) map of true object heights (metres), copied inside the regions;
    else the height map stays 0.

    Each region is rasterised once into an owner map (1 + the index of the last rectangle that
    covers a pixel, cv2.fillPoly at 1/16 px), then every map is read from per-rectangle values
    through it: the maps of painting the rectangles one over the other, bit for bit, without a
    full-image mask per rectangle (a scene has up to a few hundred).
    """
    h, w = shape
    if heights_m is not None and len(heights_m) != len(rects):
        raise ValueError(f"heights_m needs one value per rectangle ({len(rects)}), got {len(heights_m)}")
    if height_map_m is not None and np.shape(height_map_m) != (h, w):
        raise ValueError(f"height_map_m must have shape {shape}, got {np.shape(height_map_m)}")
    maps = {k: np.zeros((h, w), np.float32) for k in MAP_NAMES}
    owner = np.zeros((h, w), np.int32)
    if len(rects):
        polys = np.round(compact_polygons(np.stack([r.points for r in rects])) * 16.0).astype(np.int32)
        for i, pts in enumerate(polys):
            cv2.fillPoly(owner, [pts.reshape(-1, 1, 2)], i + 1, lineType=cv2.LINE_8, shift=4)
    painted = owner > 0
    if not painted.any():
        return maps
    who = owner[painted] - 1
    used = np.unique(who)
    table = {k: np.zeros(len(rects), np.float32) for k in MAP_NAMES}
    for i in used:
        r = rects[i]
        theta = r.angle
        table["quality"][i] = 1.0
        table["cos2"][i] = math.cos(2 * theta)
        table["sin2"][i] = math.sin(2 * theta)
        table["width"][i] = min(max(r.width / width_scale_px, 0.0), 1.0)
        if heights_m is not None:
            table["height"][i] = min(max(float(heights_m[i]) / height_scale_m, 0.0), 1.0)
    for k in ("quality", "cos2", "sin2", "width") + (("height",) if heights_m is not None else ()):
        maps[k][painted] = table[k][who]
    if heights_m is None and height_map_m is not None:
        maps["height"][painted] = np.clip(np.asarray(height_map_m, np.float32)[painted] / height_scale_m, 0, 1)
    return maps


def stack_labels(maps: dict[str, np.ndarray], names: Sequence[str]) -> np.ndarray:
    """(len(names), H, W) float32 stack of the maps in the order of the network heads."""
    return np.stack([maps[n] for n in names]).astype(np.float32)
