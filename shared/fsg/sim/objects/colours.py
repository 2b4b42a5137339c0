"""Colours (rgba, 0..1) of the objects, drawn from the object's generator: tints of a base colour,
vivid plastics, faint glass and metal finishes."""

from __future__ import annotations

import numpy as np


def tint(rng, base, spread=0.08, alpha=1.0):
    c = np.clip(np.asarray(base) + rng.uniform(-spread, spread, 3), 0.02, 1.0)
    return (*c.tolist(), alpha)


def vivid(rng):
    h = rng.uniform(0, 1)
    s, v = rng.uniform(0.5, 0.9), rng.uniform(0.45, 0.95)
    i = int(h * 6) % 6
    f = h * 6 - int(h * 6)
    p, q, t = v * (1 - s), v * (1 - f * s), v * (1 - (1 - f) * s)
    rgb = [(v, t, p), (q, v, p), (p, v, t), (p, q, v), (t, p, v), (v, p, q)][i]
    return (*rgb, 1.0)


def glass_rgba(rng):
    return tint(rng, (0.80, 0.90, 0.88), 0.1, alpha=float(rng.uniform(0.12, 0.3)))


def metal_rgba(rng, kind="steel"):
    base = {"steel": (0.72, 0.73, 0.75), "chrome": (0.85, 0.86, 0.88), "brass": (0.78, 0.62, 0.30),
            "aluminium": (0.80, 0.80, 0.82)}[kind]
    return tint(rng, base, 0.04)
