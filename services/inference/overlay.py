"""PNG of the uploaded RGB image with the ranked grasps drawn (GG-CNN style rectangles)."""

from __future__ import annotations

import base64
import math

import cv2
import numpy as np
from fsg.postprocess import AvoidZone
from fsg.preprocess import Roi
from fsg.view import NetworkView

AVOID_COLOUR = (200, 0, 200)  # BGR magenta: the request's avoided discs


def draw_grasps(rgb: np.ndarray, grasps: list[dict], roi: Roi | NetworkView | None = None,
                avoid: AvoidZone | None = None) -> np.ndarray:
    """(H, W, 3) RGB -> a copy with each grasp's closing line (red, fingers in blue), rank label and
    the network crop or view outline (grey), and the request's avoided discs (magenta; `avoid` in
    the view's pixels, drawn when `roi` is that NetworkView). grasps: dicts with pixel x, y,
    angle_rad, width_px (full image px)."""
    img = cv2.cvtColor(np.ascontiguousarray(rgb), cv2.COLOR_RGB2BGR)
    if isinstance(roi, NetworkView):
        s = roi.size - 1
        u, v = roi.view_to_source(np.array([0, s, s, 0]), np.array([0, 0, s, s]))
        cv2.polylines(img, [np.round(np.stack([u, v], -1)).astype(np.int32)], True, (128, 128, 128), 1)
    elif roi is not None:
        cv2.rectangle(img, (roi.x0, roi.y0), (roi.x0 + roi.size - 1, roi.y0 + roi.size - 1), (128, 128, 128), 1)
    if avoid is not None and isinstance(roi, NetworkView):
        t = np.linspace(0.0, 2 * math.pi, 33)[:-1]
        for cx, cy in np.asarray(avoid.centres, np.float64).reshape(-1, 2):
            u, v = roi.view_to_source(cx + avoid.radius_px * np.cos(t), cy + avoid.radius_px * np.sin(t))
            cv2.polylines(img, [np.round(np.stack([u, v], -1)).astype(np.int32)], True, AVOID_COLOUR, 1, cv2.LINE_AA)
            cu, cv_ = roi.view_to_source(np.array([cx]), np.array([cy]))
            cv2.drawMarker(img, _pt((cu[0], cv_[0])), AVOID_COLOUR, cv2.MARKER_TILTED_CROSS, 8, 1)
    for g in grasps:
        p = g["pixel"]
        x, y, a, w = p["x"], p["y"], p["angle_rad"], max(p["width_px"], 2.0)
        u = np.array([math.cos(a), -math.sin(a)])  # closing direction (fsg.geometry's pixel convention)
        v = np.array([math.sin(a), math.cos(a)])  # jaw direction
        c = np.array([x, y])
        e1, e2 = c - u * w / 2, c + u * w / 2
        jaw = v * max(w / 4, 3)
        thick = 2 if g.get("rank", 1) == 1 else 1
        colour = (0, 0, 255) if g.get("rank", 1) == 1 else (0, 160, 255)
        cv2.line(img, _pt(e1), _pt(e2), colour, thick, cv2.LINE_AA)
        for e in (e1, e2):
            cv2.line(img, _pt(e - jaw), _pt(e + jaw), (255, 80, 0), thick, cv2.LINE_AA)
        cv2.putText(img, str(g.get("rank", "")), _pt(c + np.array([4, -4])), cv2.FONT_HERSHEY_SIMPLEX, 0.4,
                    colour, 1, cv2.LINE_AA)
    return img  # BGR, ready for imencode


def _pt(p) -> tuple[int, int]:
    return int(round(float(p[0]))), int(round(float(p[1])))


def overlay_png_base64(rgb: np.ndarray, grasps: list[dict], roi: Roi | NetworkView | None = None,
                       avoid: AvoidZone | None = None) -> str:
    ok, buf = cv2.imencode(".png", draw_grasps(rgb, grasps, roi, avoid), [cv2.IMWRITE_PNG_COMPRESSION, 1])
    if not ok:
        raise RuntimeError("PNG encoding of the overlay failed")
    return base64.b64encode(buf.tobytes()).decode("ascii")
