"""Angles of undirected lines (a grasp's closing line), radians: wrapped to (-pi/2, pi/2] and
compared modulo pi."""

from __future__ import annotations

import math

import numpy as np

HALF_PI = math.pi / 2.0


def wrap_angle(theta):
    """Wrap an angle (radians, scalar or array) of an undirected line to (-pi/2, pi/2]."""
    t = np.asarray(theta, dtype=np.float64)
    w = -(np.mod(-t + HALF_PI, math.pi) - HALF_PI)  # maps to (-pi/2, pi/2]
    if np.ndim(w) == 0:
        return float(w)
    return w


def angle_difference(a, b):
    """Smallest absolute difference of two line angles, compared modulo pi, in [0, pi/2]."""
    d = np.abs(np.mod(np.asarray(a, float) - np.asarray(b, float), math.pi))
    d = np.minimum(d, math.pi - d)
    return float(d) if np.ndim(d) == 0 else d
