"""Procedural table-top patterns of the randomised world (generator fsg-sim-6).

A real cell's table is rarely a plain colour: planks, mats with grid lines, perforated boards,
stains, terrazzo, tape and printed labels. Each adds RGB edges with no depth relief under them;
a network that reads those edges as objects fails on the first unfamiliar table (session 5's
models scored 0-7 % top-1 on the unseen red checker table). The randomised world draws one
pattern per scene (`TABLE_PATTERNS`) with its own second colour and scale, so edges without
relief are common in training. A two-colour checker is deliberately not among them: the
out-of-distribution suite's `unseen_table` keeps testing a table kind training never drew.

All images are (H, W, 3) float32 in 0..1, image-space (the texture is drawn per capture).
Scales are in image pixels (at the layout's 1.0 m, 1 px is about 1.6 mm on the table).
"""

from __future__ import annotations

import colorsys

import cv2
import numpy as np

from .sensor_fields import smooth_noise

#: pattern name -> weight of its draw in the randomised world ("plain" keeps today's tables).
TABLE_PATTERNS = {"plain": 3.0, "streaks": 1.0, "grid": 1.0, "stripes": 1.0, "dots": 1.0, "blotches": 1.0,
                  "speckle": 1.0, "decals": 2.0}


def draw_pattern(rng: np.random.Generator) -> str:
    """One pattern name of `TABLE_PATTERNS`, by weight."""
    names = sorted(TABLE_PATTERNS)
    w = np.array([TABLE_PATTERNS[n] for n in names], float)
    return names[int(rng.choice(len(names), p=w / w.sum()))]


def random_colour(rng: np.random.Generator) -> np.ndarray:
    """Any colour a table or mat might have: hue uniform, saturation 0-0.9, value 0.08-0.92."""
    h, s, v = rng.uniform(0, 1), rng.uniform(0, 0.9) ** 1.5, rng.uniform(0.08, 0.92)
    return np.asarray(colorsys.hsv_to_rgb(h, s, v), np.float32)


def _second_colour(base: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """The pattern's other colour: a random one half of the time, else the base lighter or darker
    (so some patterns are faint, as worn mats are)."""
    if rng.uniform() < 0.5:
        return random_colour(rng)
    k = rng.uniform(0.15, 0.8) * (1 if rng.uniform() < 0.5 else -1)
    return np.clip(base + k * (1.0 - base) if k > 0 else base * (1 + k), 0, 1).astype(np.float32)


def _rotated_coords(h: int, w: int, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """Pixel coordinates (u', v') rotated by a random angle about a random origin."""
    vv, uu = np.mgrid[0:h, 0:w].astype(np.float32)
    a = rng.uniform(0, np.pi)
    ox, oy = rng.uniform(0, w), rng.uniform(0, h)
    c, s = np.cos(a), np.sin(a)
    return c * (uu - ox) + s * (vv - oy), -s * (uu - ox) + c * (vv - oy)


def _mask(h: int, w: int, pattern: str, rng: np.random.Generator) -> np.ndarray:
    """Where the pattern's second colour goes (float 0..1, anti-aliased where it matters)."""
    if pattern == "grid":
        u, v = _rotated_coords(h, w, rng)
        step, lw = rng.uniform(15, 80), rng.uniform(0.8, 3.0)
        return ((np.abs((u % step) - step / 2) > step / 2 - lw) |
                (np.abs((v % step) - step / 2) > step / 2 - lw)).astype(np.float32)
    if pattern == "stripes":
        u, _ = _rotated_coords(h, w, rng)
        period, duty = rng.uniform(10, 120), rng.uniform(0.15, 0.6)
        return ((u % period) < duty * period).astype(np.float32)
    if pattern == "dots":
        u, v = _rotated_coords(h, w, rng)
        period = rng.uniform(12, 60)
        r = period * rng.uniform(0.1, 0.35)
        du, dv = (u % period) - period / 2, (v % period) - period / 2
        return (du * du + dv * dv < r * r).astype(np.float32)
    if pattern == "blotches":
        f = smooth_noise((h, w), rng.uniform(10, 60), rng)
        return (f > rng.uniform(-0.3, 1.0)).astype(np.float32)
    if pattern == "speckle":
        k = int(rng.integers(1, 4))  # speck size, px
        f = rng.uniform(size=(max(1, h // k), max(1, w // k))).astype(np.float32)
        f = cv2.resize(f, (w, h), interpolation=cv2.INTER_NEAREST)
        return (f > rng.uniform(0.7, 0.95)).astype(np.float32)
    if pattern == "streaks":
        return np.clip(cv2.resize(rng.standard_normal((h // 2 + 1, 1)).astype(np.float32), (w, h),
                                  interpolation=cv2.INTER_LINEAR) * rng.uniform(0.2, 0.5) + 0.5, 0, 1)
    raise ValueError(f"unknown table pattern {pattern!r}; one of {sorted(TABLE_PATTERNS)}")


def _decals(img: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """1-6 flat marks on the table: labels, tape, paper sheets, discs, hand-written lines."""
    h, w = img.shape[:2]
    out = img.copy()
    for _ in range(int(rng.integers(1, 7))):
        colour = tuple(float(c) for c in random_colour(rng))
        cx, cy = rng.uniform(0, w), rng.uniform(0, h)
        kind = int(rng.integers(4))
        if kind == 0:  # a rectangle: label, sheet of paper, tape
            size = (rng.uniform(15, 150), rng.uniform(6, 150))
            box = cv2.boxPoints(((cx, cy), size, rng.uniform(0, 180))).astype(np.int32)
            cv2.fillPoly(out, [box], colour, lineType=cv2.LINE_AA)
        elif kind == 1:  # an ellipse: a sticker, a stain
            axes = (int(rng.uniform(5, 60)), int(rng.uniform(5, 60)))
            cv2.ellipse(out, (int(cx), int(cy)), axes, rng.uniform(0, 180), 0, 360, colour, -1, cv2.LINE_AA)
        elif kind == 2:  # an outline (a marked drop zone)
            size = (rng.uniform(30, 200), rng.uniform(30, 200))
            box = cv2.boxPoints(((cx, cy), size, rng.uniform(0, 180))).astype(np.int32)
            cv2.polylines(out, [box], True, colour, int(rng.integers(1, 5)), cv2.LINE_AA)
        else:  # writing: a few short strokes
            for _ in range(int(rng.integers(3, 12))):
                p = (int(cx + rng.uniform(-40, 40)), int(cy + rng.uniform(-15, 15)))
                q = (p[0] + int(rng.uniform(-12, 12)), p[1] + int(rng.uniform(-12, 12)))
                cv2.line(out, p, q, colour, int(rng.integers(1, 3)), cv2.LINE_AA)
    return out


def apply_pattern(img: np.ndarray, pattern: str, rng: np.random.Generator) -> np.ndarray:
    """`img` (the table's base texture, H x W x 3 float32) with `pattern` painted on ("plain": as is)."""
    if pattern == "plain":
        return img
    if pattern == "decals":
        return _decals(img, rng)
    base = img.reshape(-1, 3).mean(0)
    other = _second_colour(base, rng)
    m = _mask(img.shape[0], img.shape[1], pattern, rng)[..., None]
    shade = img / np.maximum(base, 1e-3)[None, None, :]  # keep the grain on the second colour
    return (img * (1 - m) + np.clip(other[None, None, :] * shade, 0, 1) * m).astype(np.float32)
