"""Mesh files: OBJ vertices (and faces) in the file's own units, and the pybullet_data meshes
(random_urdfs blobs 000-999, duck, mug) the mesh families use."""

from __future__ import annotations

import functools
import os

import numpy as np


def pybullet_data_path() -> str | None:
    """pybullet_data's folder, or None where it is not installed."""
    try:
        import pybullet_data  # small pure-python package: no pybullet import
    except ImportError:
        return None
    return pybullet_data.getDataPath()


def read_obj(path: str, faces: bool = False) -> tuple[np.ndarray, list[list[int]]]:
    """Vertices (N, 3) of an OBJ file in its own units and, with faces=True, its faces (0-based
    vertex indices per polygon, as written). ValueError names the line of a malformed entry."""
    vs, fs = [], []
    with open(path) as f:
        for n, line in enumerate(f, 1):
            try:
                if line.startswith("v "):
                    t = line.split()
                    if len(t) < 4:
                        raise ValueError("a vertex needs x y z")
                    vs.append([float(x) for x in t[1:4]])
                elif faces and line.startswith("f "):
                    idx = [int(tok.split("/")[0]) for tok in line.split()[1:]]
                    fs.append([i - 1 if i > 0 else len(vs) + i for i in idx])
            except ValueError as exc:
                raise ValueError(f"line {n}: {exc}") from None
    return np.asarray(vs, dtype=float).reshape(-1, 3), fs


@functools.lru_cache(maxsize=4096)
def obj_vertices(path: str) -> np.ndarray:
    """The vertices (N, 3) of an OBJ file, in its own units (read-only array)."""
    v = read_obj(path)[0]
    v.setflags(write=False)
    return v


def obj_extent(path: str) -> tuple[np.ndarray, np.ndarray]:
    """The (min, max) corners (3,) of an OBJ file's vertices, in its own units."""
    v = obj_vertices(path)
    return v.min(axis=0), v.max(axis=0)


def blob_path(i: int) -> str:
    """Path of random_urdfs mesh number i (000-999) in pybullet_data."""
    return os.path.join(pybullet_data_path(), "random_urdfs", f"{i:03d}", f"{i:03d}.obj")


def mesh_ok(path: str) -> bool:
    """A mesh with finite vertices and a non-degenerate extent (some random_urdfs hold NaNs)."""
    if not os.path.exists(path):
        return False
    lo, hi = obj_extent(path)
    return bool(np.all(np.isfinite(lo)) and np.all(np.isfinite(hi)) and np.all(hi - lo > 1e-6))
