"""Areas and intersections of convex polygons in the pixel plane: (N, 2) vertex arrays, pixels."""

from __future__ import annotations

import numpy as np


def polygon_area(p: np.ndarray) -> float:
    """Signed area (px^2) of a polygon (N, 2): positive when counter-clockwise in (x, y)."""
    x, y = p[:, 0], p[:, 1]
    return 0.5 * float(np.dot(x, np.roll(y, -1)) - np.dot(y, np.roll(x, -1)))


def _ccw(p: np.ndarray) -> np.ndarray:
    return p if polygon_area(p) >= 0 else p[::-1]


def _clip_convex(subject: np.ndarray, clip: np.ndarray) -> np.ndarray:
    """Sutherland-Hodgman clipping of a convex polygon by a counter-clockwise convex polygon."""
    out = list(subject)
    n = len(clip)
    for i in range(n):
        a, b = clip[i], clip[(i + 1) % n]
        edge = b - a
        inp, out = out, []
        if not inp:
            break

        def side(p, a=a, edge=edge):
            return edge[0] * (p[1] - a[1]) - edge[1] * (p[0] - a[0])

        for j in range(len(inp)):
            cur, prev = inp[j], inp[j - 1]
            sc, sp = side(cur), side(prev)
            if sc >= 0:
                if sp < 0:
                    out.append(prev + (cur - prev) * (sp / (sp - sc)))
                out.append(cur)
            elif sp >= 0:
                out.append(prev + (cur - prev) * (sp / (sp - sc)))
    return np.array(out) if out else np.zeros((0, 2))


def convex_iou(p: np.ndarray, q: np.ndarray) -> float:
    """Intersection over union (0..1) of two convex polygons (N, 2), either winding."""
    inter_poly = _clip_convex(_ccw(p), _ccw(q))
    inter = abs(polygon_area(inter_poly)) if len(inter_poly) >= 3 else 0.0
    union = abs(polygon_area(p)) + abs(polygon_area(q)) - inter
    return float(inter / union) if union > 0 else 0.0
