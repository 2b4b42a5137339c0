"""Tiny synthetic grasp scenes for the model tests (no simulator needed)."""

import math

import numpy as np
from fsg.geometry import GraspRectangle
from fsg.train.datasets import GraspSample


def toy_scene(rng: np.random.Generator, size: int = 300, transparent: bool = False) -> GraspSample:
    """A coloured box on a flat table (depth 1.0 m) with one grasp across its short side.

    transparent=True: the box is invisible in depth (the table shows through), visible in RGB.
    """
    rgb = np.full((size, size, 3), 90, np.uint8)
    depth = np.full((size, size), 1.0, np.float32)
    cx, cy = rng.uniform(0.35 * size, 0.65 * size, 2)
    length, thick = rng.uniform(0.15 * size, 0.25 * size), rng.uniform(0.06 * size, 0.1 * size)
    ang = rng.uniform(-math.pi / 2, math.pi / 2)  # box long axis
    h = float(rng.uniform(0.02, 0.1))
    box = GraspRectangle.from_grasp(cx, cy, ang, length, thick)
    import cv2

    pts = np.round(box.points).astype(np.int32).reshape(-1, 1, 2)
    cv2.fillPoly(rgb, [pts], (230, 60, 40))
    if not transparent:
        m = np.zeros((size, size), np.uint8)
        cv2.fillPoly(m, [pts], 1)
        depth[m.astype(bool)] = 1.0 - h
    grasp = GraspRectangle.from_grasp(cx, cy, ang + math.pi / 2, thick * 1.6, thick * 0.8)
    cat = ("transparent",) if transparent else ("opaque",)
    return GraspSample(rgb, depth, [grasp], [h], [cat], [0], None, f"toy{int(cx)}_{int(cy)}")


def toy_samples(n: int, seed: int = 0, size: int = 300):
    rng = np.random.default_rng(seed)
    return [toy_scene(rng, size, transparent=bool(i % 2)) for i in range(n)]
