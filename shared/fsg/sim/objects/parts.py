"""Geometry of the primitive parts in the body frame (metres): quaternions (x, y, z, w), rings of
boxes, rotated parts, bounding boxes, centring (`assemble`) and masses (kg) from volumes (m^3)."""

from __future__ import annotations

import math

import numpy as np

from .meshes import obj_vertices
from .spec import Part


def solid_mass(volume, density):
    """Mass (kg, at least 5 g) of a solid of `volume` (m^3) and `density` (kg/m^3)."""
    return float(max(0.005, volume * density))


def shell_mass(r, h, wall, density):
    """Mass (kg) of an open cylindrical shell: radius r, height h, wall thickness (m), floor included."""
    return solid_mass((2 * math.pi * r * h + math.pi * r * r) * wall, density)


def parts_volume(parts) -> float:
    """Volume (m^3) of box / cylinder parts that do not overlap much (cutlery, tools)."""
    return float(sum(8 * np.prod(p.size) if p.kind == "box" else math.pi * p.size[0] ** 2 * p.size[1]
                     for p in parts))


def quat_axis(axis, angle):
    """Quaternion (x, y, z, w) of a rotation by `angle` (rad) about `axis`."""
    a = np.asarray(axis, float) / np.linalg.norm(axis)
    s = math.sin(angle / 2)
    return (float(a[0] * s), float(a[1] * s), float(a[2] * s), float(math.cos(angle / 2)))


def quat_mul(q1, q2):
    """Hamilton product q1 * q2 of quaternions (x, y, z, w): q2 first, then q1."""
    x1, y1, z1, w1 = q1
    x2, y2, z2, w2 = q2
    return (w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2, w1 * y2 - x1 * z2 + y1 * w2 + z1 * x2,
            w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2, w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2)


def quat_zy(yaw, pitch):
    """Rotation by `yaw` about z after `pitch` about y (rad), as a quaternion (x, y, z, w)."""
    return quat_mul(quat_axis((0, 0, 1), yaw), quat_axis((0, 1, 0), pitch))


def rotation_matrix(q) -> np.ndarray:
    """3 x 3 rotation matrix of a quaternion (x, y, z, w)."""
    x, y, z, w = q
    return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                     [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                     [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]])


def ring_of_boxes(n, rc, half, z=0.0, tilt=0.0) -> list[Part]:
    """n boxes (half extents `half`: radial, tangential, vertical) on a circle of radius rc (m)
    about the body z axis at height z, each leaning outwards by `tilt` rad: a wall, rim or hex."""
    out = []
    for k in range(n):
        a = 2 * math.pi * k / n
        out.append(Part("box", half, (rc * math.cos(a), rc * math.sin(a), z), quat_zy(a, -tilt)))
    return out


def rotate_parts(parts, q, pivot=(0.0, 0.0, 0.0)) -> list[Part]:
    """The parts rotated by quaternion q (x, y, z, w) about `pivot` (body frame, m)."""
    R, c = rotation_matrix(q), np.asarray(pivot, float)
    return [Part(p.kind, p.size, tuple(float(v) for v in R @ (np.asarray(p.pos) - c) + c),
                 quat_mul(q, p.quat), p.mesh) for p in parts]


def part_points(p: Part) -> np.ndarray:
    """Points (N, 3) whose bounding box is the part's, in the body frame (m)."""
    R = rotation_matrix(p.quat)
    if p.kind == "box":
        local = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)]) * np.asarray(p.size)
    elif p.kind == "cylinder":
        r, ln = p.size
        a = np.linspace(0, 2 * math.pi, 73)
        rim = np.stack([r * np.cos(a), r * np.sin(a), np.zeros_like(a)], axis=1)
        local = np.concatenate([rim + (0, 0, -ln / 2), rim + (0, 0, ln / 2)])
    elif p.kind == "sphere":
        return np.asarray(p.pos) + np.array([[s * p.size[0] if i == j else 0.0 for j in range(3)]
                                             for i in range(3) for s in (-1, 1)])
    elif p.kind == "mesh":
        local = obj_vertices(p.mesh) * np.asarray(p.size)
    else:
        raise ValueError(f"unknown part kind {p.kind!r}")
    return local @ R.T + np.asarray(p.pos)


def assemble(parts) -> tuple[tuple[Part, ...], tuple[float, float, float]]:
    """Shift the parts so that the body origin is the centre of their bounding box; returns the
    shifted parts and the box extents (x, y, z), metres (the canonical pose's `dims`)."""
    pts = np.concatenate([part_points(p) for p in parts])
    lo, hi = pts.min(axis=0), pts.max(axis=0)
    c = (lo + hi) / 2
    out = tuple(Part(p.kind, p.size, tuple(float(v) for v in np.asarray(p.pos) - c), p.quat, p.mesh) for p in parts)
    return out, tuple(float(d) for d in hi - lo)


def lay_along_x(parts):
    """Parts built along z, turned to lie along x (rotation of +90 deg about y)."""
    return rotate_parts(parts, quat_axis((0, 1, 0), math.pi / 2))
