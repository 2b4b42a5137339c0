"""Motion helpers of the simulation adapter: the orientation of a top-down tool (quaternion, xyzw)
at a yaw (rad) about world z, the symmetric hand's nearest equivalent yaw, and the trapezoidal
velocity profile of a linear TCP motion (m, m/s, m/s^2, s)."""

from __future__ import annotations

import math

import numpy as np


def _down_quat(yaw: float):
    """Quaternion (xyzw) of a tool pointing down (tool z = world -z) with tool x at `yaw`."""
    c, s = math.cos(yaw), math.sin(yaw)
    R = np.array([[c, s, 0.0], [s, -c, 0.0], [0.0, 0.0, -1.0]])
    return _mat_to_quat(R)


def _mat_to_quat(R: np.ndarray):
    tr = R[0, 0] + R[1, 1] + R[2, 2]
    if tr > 0:
        s = math.sqrt(tr + 1.0) * 2
        return ((R[2, 1] - R[1, 2]) / s, (R[0, 2] - R[2, 0]) / s, (R[1, 0] - R[0, 1]) / s, 0.25 * s)
    i = int(np.argmax([R[0, 0], R[1, 1], R[2, 2]]))
    j, k = (i + 1) % 3, (i + 2) % 3
    s = math.sqrt(1.0 + R[i, i] - R[j, j] - R[k, k]) * 2
    q = [0.0, 0.0, 0.0, 0.0]
    q[i] = 0.25 * s
    q[j] = (R[j, i] + R[i, j]) / s
    q[k] = (R[k, i] + R[i, k]) / s
    q[3] = (R[k, j] - R[j, k]) / s
    return tuple(q)


def _closest_yaw(yaw: float, current: float) -> float:
    """The yaw equivalent to `yaw` modulo pi (a two-finger hand is symmetric) nearest `current`."""
    return yaw + math.pi * round((current - yaw) / math.pi)


def trapezoid(distance: float, v_max: float, a_max: float):
    """Duration (s) and s(t) in [0, 1] of a trapezoidal (or triangular) velocity profile."""
    if distance <= 1e-9:
        return 0.0, lambda t: 1.0
    t_acc = v_max / a_max
    if a_max * t_acc * t_acc >= distance:  # triangular
        t_acc = math.sqrt(distance / a_max)
        v_max = a_max * t_acc
    t_flat = (distance - a_max * t_acc * t_acc) / v_max
    T = 2 * t_acc + t_flat

    def s(t: float) -> float:
        t = min(max(t, 0.0), T)
        if t < t_acc:
            d = 0.5 * a_max * t * t
        elif t < t_acc + t_flat:
            d = 0.5 * a_max * t_acc * t_acc + v_max * (t - t_acc)
        else:
            r = T - t
            d = distance - 0.5 * a_max * r * r
        return min(1.0, d / distance)

    return T, s
