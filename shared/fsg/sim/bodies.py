"""The PyBullet bodies of the cell (world frame, metres): the static table and basket of the
layout, and the collision and visual shapes of an object's parts (body frame)."""

from __future__ import annotations

import pybullet as pb

from .layout import BASKET_CENTER, BASKET_INNER, BASKET_WALL_H, BASKET_WALL_T, TABLE_HALF
from .objects import ObjectSpec, Part


def build_table(client: int) -> int:
    """The table slab (top at z = 0, lateral friction 0.8) in physics client `client`; its body id."""
    c = client
    col = pb.createCollisionShape(pb.GEOM_BOX, halfExtents=TABLE_HALF, physicsClientId=c)
    vis = pb.createVisualShape(pb.GEOM_BOX, halfExtents=TABLE_HALF, rgbaColor=(0.6, 0.5, 0.4, 1),
                               physicsClientId=c)
    b = pb.createMultiBody(0, col, vis, basePosition=(0, 0, -TABLE_HALF[2]), physicsClientId=c)
    pb.changeDynamics(b, -1, lateralFriction=0.8, physicsClientId=c)
    return b


def build_basket(client: int) -> int:
    """The basket (floor and four walls) at BASKET_CENTER in physics client `client`; its body id."""
    c = client
    a, h, t = BASKET_INNER / 2, BASKET_WALL_H, BASKET_WALL_T
    half = [(a + t, a + t, 0.002)]
    pos = [(0, 0, 0.002)]
    for sx, sy in ((1, 0), (-1, 0), (0, 1), (0, -1)):
        half.append((t / 2, a + t, h / 2) if sx else (a + t, t / 2, h / 2))
        pos.append((sx * (a + t / 2), sy * (a + t / 2), h / 2))
    n = len(half)
    col = pb.createCollisionShapeArray([pb.GEOM_BOX] * n, halfExtents=half, collisionFramePositions=pos,
                                       physicsClientId=c)
    vis = pb.createVisualShapeArray([pb.GEOM_BOX] * n, halfExtents=half, visualFramePositions=pos,
                                    rgbaColors=[(0.25, 0.35, 0.6, 1)] * n, physicsClientId=c)
    return pb.createMultiBody(0, col, vis, basePosition=BASKET_CENTER, physicsClientId=c)


def object_shapes(client: int, spec: ObjectSpec) -> tuple[int, int]:
    """(collision, visual) shape ids of the parts of `spec` in physics client `client` (opaque
    colour: the RGB compositing draws the materials); RuntimeError when PyBullet refuses them."""
    c = client
    kw_c = dict(shapeTypes=[], halfExtents=[], radii=[], lengths=[], fileNames=[], meshScales=[],
                collisionFramePositions=[], collisionFrameOrientations=[])
    kw_v = dict(shapeTypes=[], halfExtents=[], radii=[], lengths=[], fileNames=[], meshScales=[],
                visualFramePositions=[], visualFrameOrientations=[], rgbaColors=[])
    for p in spec.parts:
        st, he, r, ln, fn, ms = _part_args(p)
        for kw in (kw_c, kw_v):
            kw["shapeTypes"].append(st)
            kw["halfExtents"].append(he)
            kw["radii"].append(r)
            kw["lengths"].append(ln)
            kw["fileNames"].append(fn)
            kw["meshScales"].append(ms)
        kw_c["collisionFramePositions"].append(p.pos)
        kw_c["collisionFrameOrientations"].append(p.quat)
        kw_v["visualFramePositions"].append(p.pos)
        kw_v["visualFrameOrientations"].append(p.quat)
        kw_v["rgbaColors"].append((*spec.rgba[:3], 1.0))
    col = pb.createCollisionShapeArray(physicsClientId=c, **kw_c)
    vis = pb.createVisualShapeArray(physicsClientId=c, **kw_v)
    if col < 0 or vis < 0:
        raise RuntimeError(f"pybullet could not build the shapes of {spec.shape_id}")
    return col, vis


def _part_args(p: Part):
    if p.kind == "box":
        return pb.GEOM_BOX, list(p.size), 0.0, 0.0, "", [1, 1, 1]
    if p.kind == "cylinder":
        return pb.GEOM_CYLINDER, [0, 0, 0], float(p.size[0]), float(p.size[1]), "", [1, 1, 1]
    if p.kind == "sphere":
        return pb.GEOM_SPHERE, [0, 0, 0], float(p.size[0]), 0.0, "", [1, 1, 1]
    if p.kind == "mesh":
        return pb.GEOM_MESH, [0, 0, 0], 0.0, 0.0, p.mesh, list(p.size)
    raise ValueError(f"unknown part kind {p.kind!r}")
