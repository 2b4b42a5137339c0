"""Mesh families: objects of pybullet_data meshes scaled to the hand (blob: random_urdfs, duck,
mug; opaque); each a generator (split, seed, rng) -> ObjectSpec like the procedural families."""

from __future__ import annotations

import math
import os

import numpy as np

from .colours import vivid
from .meshes import blob_path, mesh_ok, obj_extent, pybullet_data_path
from .parts import quat_axis, solid_mass
from .spec import Part, make_spec


def mesh_spec(split, family, seed, path, rng, material, rgba, target_range=(0.04, 0.075), up_axis="z"):
    """An object of the OBJ mesh at `path` scaled so that its narrower horizontal side is drawn from
    target_range (m; the longest side <= 0.12 m) and centred; up_axis "y" turns a Y-up mesh upright."""
    lo, hi = obj_extent(path)
    ext = hi - lo
    if up_axis == "y":  # Y-up mesh: rotate +90 deg about x so mesh +y becomes +z
        q = quat_axis((1, 0, 0), math.pi / 2)
        ext = np.array([ext[0], ext[2], ext[1]])
        centre = (lo + hi) / 2
        centre = np.array([centre[0], -centre[2], centre[1]])
    else:
        q = (0.0, 0.0, 0.0, 1.0)
        centre = (lo + hi) / 2
    s = rng.uniform(*target_range) / max(min(ext[0], ext[1]), 1e-6)
    s = min(s, 0.12 / max(ext))  # keep the longest side <= 12 cm
    dims = ext * s
    pos = tuple(float(-c * s) for c in centre)
    parts = (Part("mesh", (s, s, s), pos, q, mesh=path),)
    vol = float(np.prod(dims)) * 0.5
    return make_spec(split, family, seed, material, parts, dims, solid_mass(vol, 500), rgba, friction=0.8,
                     upright_prob=0.5)


def blob(split, seed, rng):
    """The random_urdfs mesh number `seed` (000-999) as a vivid plastic object."""
    path = blob_path(seed)
    if not mesh_ok(path):
        raise ValueError(f"random_urdfs mesh {seed:03d} is degenerate")
    return mesh_spec(split, "blob", seed, path, rng, "plastic", vivid(rng))


def duck(split, seed, rng):
    """The pybullet_data duck (Y-up mesh), yellow plastic, 50-75 mm across."""
    path = os.path.join(pybullet_data_path(), "duck_vhacd.obj")
    return mesh_spec(split, "duck", seed, path, rng, "plastic", (0.95, 0.85, 0.2, 1.0), target_range=(0.05, 0.075),
                     up_axis="y")


def mug(split, seed, rng):
    """The pybullet_data mug, a vivid ceramic, 50-75 mm across."""
    path = os.path.join(pybullet_data_path(), os.path.join("objects", "mug.obj"))
    rgba = vivid(rng)
    return mesh_spec(split, "mug", seed, path, rng, "ceramic", rgba, target_range=(0.05, 0.075), up_axis="z")
