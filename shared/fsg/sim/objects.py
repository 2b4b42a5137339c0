"""Procedural object families, materials and the fixed train / test object split.

Every object is an `ObjectSpec`: a rigid body built from primitive parts (boxes, cylinders,
spheres) or a pybullet_data mesh, with a material that decides how the fuzzy-depth sensor and
the RGB compositing treat it. Units: metres, kilograms. Body frame: origin at the centre of the
bounding box of the canonical (upright) pose, z up.

Families (paper Sec. IV: transparent, specular, flat < 10 mm and small household items, plus
ordinary opaque objects; several attributes allowed):

    transparent: glass, bottle, jar, card_cover (flat), pen_holder (transparent + specular rim)
    specular:    bowl, spoon, metal_cap, key (flat + small), coin (flat + small)
    flat:        card, sheet, coin, key, card_cover
    small:       dice, battery, eraser, metal_cap, coin
    opaque:      box, can, blob (pybullet_data random_urdfs meshes), duck / mug meshes

Categories (`ObjectSpec.categories`, any of CATEGORIES) follow from geometry and material:
"transparent" / "specular" from the material's optical class, "flat" when the canonical
height is < 10 mm, "small" when the largest dimension is <= 40 mm, "opaque" for a diffuse
material that is neither flat nor small (the ordinary objects a depth camera sees well).

Split: `object_library("train")` and `object_library("test")` are deterministic. Train objects
use generator seeds 0..N-1 of each family and the random_urdfs meshes 000-899; the 24 test
objects (as in the paper) use seeds >= 100000 and meshes 900-999, so no seed or shape id is
shared. Every object fits a two-finger hand of 0.10 m opening: at least one horizontal
dimension of its canonical pose is <= 0.08 m.
"""

from __future__ import annotations

import functools
import math
import os
from dataclasses import dataclass, field

import numpy as np

CATEGORIES = ("transparent", "specular", "flat", "small", "opaque")
FLAT_MAX_HEIGHT_M = 0.010
SMALL_MAX_DIM_M = 0.040
MAX_GRASP_DIM_M = 0.080

# material name -> optical class used by the sensor model ("transparent", "specular", "diffuse")
MATERIALS: dict[str, str] = {
    "glass": "transparent",
    "clear_plastic": "transparent",
    "steel": "specular",
    "chrome": "specular",
    "brass": "specular",
    "aluminium": "specular",
    "plastic": "diffuse",
    "paper": "diffuse",
    "wood": "diffuse",
    "ceramic": "diffuse",
    "rubber": "diffuse",
    "cardboard": "diffuse",
}


def optical_class(material: str) -> str:
    """Optical class ("transparent", "specular", "diffuse") of a material name (or a class name)."""
    if material in ("transparent", "specular", "diffuse"):
        return material
    try:
        return MATERIALS[material]
    except KeyError:
        raise ValueError(f"unknown material {material!r}; known: {sorted(MATERIALS)}") from None


@dataclass(frozen=True)
class Part:
    """One primitive of a compound body, in the body frame (metres).

    kind: "box" (size = half extents x, y, z), "cylinder" (size = radius, length; axis z),
    "sphere" (size = radius,) or "mesh" (size = scale x, y, z; mesh = path of an OBJ file).
    """

    kind: str
    size: tuple[float, ...]
    pos: tuple[float, float, float] = (0.0, 0.0, 0.0)
    quat: tuple[float, float, float, float] = (0.0, 0.0, 0.0, 1.0)
    mesh: str | None = None


@dataclass(frozen=True)
class ObjectSpec:
    """A graspable object: geometry (parts), material, physics and how it is dropped.

    dims: bounding-box extents (x, y, z) of the canonical pose, metres; height_m = dims[2].
    upright_prob: probability of dropping it in the canonical pose (else a random tumble).
    """

    shape_id: str
    family: str
    categories: frozenset
    material: str
    dims: tuple[float, float, float]
    height_m: float
    mass: float
    rgba: tuple[float, float, float, float]
    friction: float
    parts: tuple[Part, ...] = field(repr=False)
    seed: int = 0
    split: str = "train"
    upright_prob: float = 1.0

    @property
    def optical(self) -> str:
        return optical_class(self.material)


def _categories(material: str, dims) -> frozenset:
    cats = set()
    opt = optical_class(material)
    if opt == "transparent":
        cats.add("transparent")
    if opt == "specular":
        cats.add("specular")
    if dims[2] < FLAT_MAX_HEIGHT_M:
        cats.add("flat")
    if max(dims) <= SMALL_MAX_DIM_M:
        cats.add("small")
    if opt == "diffuse" and not cats & {"flat", "small"}:
        cats.add("opaque")
    return frozenset(cats)


def _spec(split, family, seed, material, parts, dims, mass, rgba, friction=0.8, upright_prob=1.0,
          extra_categories=()) -> ObjectSpec:
    dims = tuple(float(d) for d in dims)
    if min(dims[0], dims[1]) > MAX_GRASP_DIM_M + 1e-9:
        raise ValueError(f"{family}/{seed}: no horizontal dimension <= {MAX_GRASP_DIM_M} m: {dims}")
    cats = _categories(material, dims) | frozenset(extra_categories)
    return ObjectSpec(
        shape_id=f"{split}/{family}/{seed:06d}", family=family, categories=cats, material=material,
        dims=dims, height_m=dims[2], mass=float(mass), rgba=tuple(float(c) for c in rgba),
        friction=float(friction), parts=tuple(parts), seed=int(seed), split=split,
        upright_prob=float(upright_prob))


# ----------------------------------------------------------------------------- colours

def _tint(rng, base, spread=0.08, alpha=1.0):
    c = np.clip(np.asarray(base) + rng.uniform(-spread, spread, 3), 0.02, 1.0)
    return (*c.tolist(), alpha)


def _vivid(rng):
    h = rng.uniform(0, 1)
    s, v = rng.uniform(0.5, 0.9), rng.uniform(0.45, 0.95)
    i = int(h * 6) % 6
    f = h * 6 - int(h * 6)
    p, q, t = v * (1 - s), v * (1 - f * s), v * (1 - (1 - f) * s)
    rgb = [(v, t, p), (q, v, p), (p, v, t), (p, q, v), (t, p, v), (v, p, q)][i]
    return (*rgb, 1.0)


def _glass_rgba(rng):
    return _tint(rng, (0.80, 0.90, 0.88), 0.1, alpha=float(rng.uniform(0.12, 0.3)))


def _metal_rgba(rng, kind="steel"):
    base = {"steel": (0.72, 0.73, 0.75), "chrome": (0.85, 0.86, 0.88), "brass": (0.78, 0.62, 0.30),
            "aluminium": (0.80, 0.80, 0.82)}[kind]
    return _tint(rng, base, 0.04)


def _mass(volume, density):
    return float(max(0.005, volume * density))


# ----------------------------------------------------------------------------- families
# Each family generator: (split, seed, rng) -> ObjectSpec. All dimensions in metres.

def _glass(split, seed, rng):
    r = rng.uniform(0.024, 0.038)
    h = rng.uniform(0.07, 0.12)
    taper = rng.uniform(0.75, 1.0)  # bottom radius / top radius: a stack of 2 cylinders
    parts = (Part("cylinder", (r * taper, h / 2), (0, 0, -h / 4)), Part("cylinder", (r, h / 2), (0, 0, h / 4)))
    mat = "glass" if rng.uniform() < 0.6 else "clear_plastic"
    return _spec(split, "glass", seed, mat, parts, (2 * r, 2 * r, h), _mass(math.pi * r * r * h, 180),
                 _glass_rgba(rng), friction=0.6, upright_prob=0.75)


def _bottle(split, seed, rng):
    r = rng.uniform(0.022, 0.036)
    hb = rng.uniform(0.09, 0.15)
    rn = r * rng.uniform(0.35, 0.5)
    hn = rng.uniform(0.03, 0.05)
    h = hb + hn
    parts = (Part("cylinder", (r, hb), (0, 0, -h / 2 + hb / 2)),
             Part("cylinder", (rn, hn), (0, 0, h / 2 - hn / 2)))
    mat = "clear_plastic" if rng.uniform() < 0.6 else "glass"
    return _spec(split, "bottle", seed, mat, parts, (2 * r, 2 * r, h), _mass(math.pi * r * r * hb, 120),
                 _glass_rgba(rng), friction=0.6, upright_prob=0.5)


def _jar(split, seed, rng):
    r = rng.uniform(0.028, 0.038)
    h = rng.uniform(0.05, 0.09)
    hl = rng.uniform(0.008, 0.014)
    parts = (Part("cylinder", (r, h - hl), (0, 0, -hl / 2)), Part("cylinder", (r * 1.02, hl), (0, 0, h / 2 - hl / 2)))
    return _spec(split, "jar", seed, "glass", parts, (2.04 * r, 2.04 * r, h), _mass(math.pi * r * r * h, 250),
                 _glass_rgba(rng), friction=0.6, upright_prob=0.85)


def _card_cover(split, seed, rng):
    lx, ly = rng.uniform(0.06, 0.095), rng.uniform(0.045, 0.075)
    lz = rng.uniform(0.002, 0.006)
    parts = (Part("box", (lx / 2, ly / 2, lz / 2)),)
    return _spec(split, "card_cover", seed, "clear_plastic", parts, (lx, ly, lz), _mass(lx * ly * lz, 1100),
                 _glass_rgba(rng), friction=0.5)


def _pen_holder(split, seed, rng):
    """A transparent square tube (open-ish top shown as a hollow: 4 walls + a floor)."""
    a = rng.uniform(0.045, 0.07)
    h = rng.uniform(0.07, 0.10)
    t = 0.004
    parts = [Part("box", (a / 2, a / 2, t / 2), (0, 0, -h / 2 + t / 2))]
    for sx, sy, hx, hy in ((1, 0, t / 2, a / 2), (-1, 0, t / 2, a / 2), (0, 1, a / 2, t / 2), (0, -1, a / 2, t / 2)):
        parts.append(Part("box", (hx, hy, h / 2), (sx * (a / 2 - t / 2), sy * (a / 2 - t / 2), 0)))
    return _spec(split, "pen_holder", seed, "glass", parts, (a, a, h), _mass(4 * a * h * t, 2500),
                 _glass_rgba(rng), friction=0.6, upright_prob=0.8, extra_categories=("specular",))


def _bowl(split, seed, rng):
    """A small stainless bowl: floor disc and a ring of wall segments (outer diameter <= 80 mm)."""
    r = rng.uniform(0.03, 0.04)
    h = rng.uniform(0.025, 0.045)
    t = 0.003
    n = 14
    parts = [Part("cylinder", (r * 0.7, t), (0, 0, -h / 2 + t / 2))]
    seg = 2 * r * math.tan(math.pi / n) * 1.05
    flare = math.atan2(r * 0.3, h)  # walls lean outwards
    for k in range(n):
        a = 2 * math.pi * k / n
        rc = r * 0.85
        q = _quat_zy(a, -flare)
        parts.append(Part("box", (t / 2, seg / 2, h / 2 / math.cos(flare)), (rc * math.cos(a), rc * math.sin(a), 0), q))
    kind = "steel" if rng.uniform() < 0.7 else "chrome"
    # 0.8 mm sheet steel (the collision walls are thicker): 60-90 g like a small stainless bowl
    return _spec(split, "bowl", seed, kind, parts, (2 * r, 2 * r, h), _mass(2 * math.pi * r * (h + 0.5 * r) * 0.0008, 7800),
                 _metal_rgba(rng, kind), friction=0.5, upright_prob=0.9)


def _spoon(split, seed, rng):
    L = rng.uniform(0.11, 0.16)
    rb = rng.uniform(0.015, 0.02)
    hw = rng.uniform(0.005, 0.008)
    hz = rng.uniform(0.003, 0.005)
    zb = rng.uniform(0.008, 0.012)
    lh = L - 2 * rb
    parts = (Part("cylinder", (rb, zb), (L / 2 - rb, 0, 0)),
             Part("box", (lh / 2, hw, hz / 2), (-L / 2 + lh / 2, 0, -zb / 2 + hz / 2)))
    kind = "steel" if rng.uniform() < 0.6 else "chrome"
    return _spec(split, "spoon", seed, kind, parts, (L, 2 * rb, zb), _mass(lh * 2 * hw * hz + math.pi * rb * rb * zb * 0.3, 7800),
                 _metal_rgba(rng, kind), friction=0.5)


def _metal_cap(split, seed, rng):
    r = rng.uniform(0.012, 0.03)
    h = rng.uniform(0.006, 0.02)
    kind = ("aluminium", "steel", "brass")[int(rng.integers(3))]
    parts = (Part("cylinder", (r, h)),)
    return _spec(split, "metal_cap", seed, kind, parts, (2 * r, 2 * r, h), _mass(math.pi * r * r * h, 1500),
                 _metal_rgba(rng, kind), friction=0.5, upright_prob=0.9)


def _key(split, seed, rng):
    rh = rng.uniform(0.009, 0.014)
    lb = rng.uniform(0.025, 0.04)
    wb = rng.uniform(0.006, 0.009)
    t = rng.uniform(0.0018, 0.003)
    L = 2 * rh + lb
    parts = (Part("cylinder", (rh, t), (-L / 2 + rh, 0, 0)),
             Part("box", (lb / 2, wb / 2, t / 2), (L / 2 - lb / 2, 0, 0)),
             Part("box", (lb / 5, wb / 2 * 0.6, t / 2), (L / 2 - lb / 2, wb * 0.55, 0)))
    kind = "brass" if rng.uniform() < 0.5 else "steel"
    return _spec(split, "key", seed, kind, parts, (L, 2 * rh, t), _mass(math.pi * rh * rh * t + lb * wb * t, 8500),
                 _metal_rgba(rng, kind), friction=0.5)


def _coin(split, seed, rng):
    r = rng.uniform(0.009, 0.015)
    t = rng.uniform(0.0015, 0.003)
    kind = ("brass", "steel", "aluminium")[int(rng.integers(3))]
    parts = (Part("cylinder", (r, t)),)
    return _spec(split, "coin", seed, kind, parts, (2 * r, 2 * r, t), _mass(math.pi * r * r * t, 8000),
                 _metal_rgba(rng, kind), friction=0.5)


def _card(split, seed, rng):
    lx, ly = rng.uniform(0.075, 0.09), rng.uniform(0.048, 0.058)
    lz = rng.uniform(0.0008, 0.0015)
    parts = (Part("box", (lx / 2, ly / 2, lz / 2)),)
    return _spec(split, "card", seed, "plastic", parts, (lx, ly, lz), _mass(lx * ly * lz, 1300), _vivid(rng), friction=0.6)


def _sheet(split, seed, rng):
    lx, ly = rng.uniform(0.07, 0.11), rng.uniform(0.05, 0.075)
    lz = rng.uniform(0.0005, 0.001)
    mat = "paper" if rng.uniform() < 0.7 else "cardboard"
    parts = (Part("box", (lx / 2, ly / 2, lz / 2)),)
    rgba = _tint(rng, (0.92, 0.92, 0.88), 0.06) if mat == "paper" else _tint(rng, (0.65, 0.5, 0.33), 0.08)
    return _spec(split, "sheet", seed, mat, parts, (lx, ly, lz), _mass(lx * ly * lz, 800), rgba, friction=0.7)


def _dice(split, seed, rng):
    a = rng.uniform(0.014, 0.028)
    mat = "plastic" if rng.uniform() < 0.7 else "wood"
    parts = (Part("box", (a / 2, a / 2, a / 2)),)
    return _spec(split, "dice", seed, mat, parts, (a, a, a), _mass(a ** 3, 900), _vivid(rng), friction=0.7,
                 upright_prob=0.0)


def _battery(split, seed, rng):
    r = rng.uniform(0.006, 0.009)
    L = rng.uniform(0.028, 0.04)
    q = _quat_axis((0, 1, 0), math.pi / 2)
    parts = (Part("cylinder", (r, L), quat=q),)
    return _spec(split, "battery", seed, "plastic", parts, (L, 2 * r, 2 * r), _mass(math.pi * r * r * L, 2500),
                 _vivid(rng), friction=0.7)


def _eraser(split, seed, rng):
    lx, ly, lz = rng.uniform(0.025, 0.04), rng.uniform(0.012, 0.02), rng.uniform(0.008, 0.012)
    parts = (Part("box", (lx / 2, ly / 2, lz / 2)),)
    return _spec(split, "eraser", seed, "rubber", parts, (lx, ly, lz), _mass(lx * ly * lz, 1200), _vivid(rng), friction=0.9)


def _box(split, seed, rng):
    lx, ly, lz = rng.uniform(0.03, 0.07), rng.uniform(0.04, 0.1), rng.uniform(0.03, 0.08)
    mat = ("cardboard", "plastic", "wood")[int(rng.integers(3))]
    parts = (Part("box", (lx / 2, ly / 2, lz / 2)),)
    return _spec(split, "box", seed, mat, parts, (lx, ly, lz), _mass(lx * ly * lz, 300), _vivid(rng), friction=0.8,
                 upright_prob=0.6)


def _can(split, seed, rng):
    r = rng.uniform(0.022, 0.036)
    h = rng.uniform(0.05, 0.11)
    mat = ("ceramic", "plastic", "cardboard")[int(rng.integers(3))]
    parts = (Part("cylinder", (r, h)),)
    return _spec(split, "can", seed, mat, parts, (2 * r, 2 * r, h), _mass(math.pi * r * r * h, 400), _vivid(rng),
                 friction=0.8, upright_prob=0.6)


def _quat_axis(axis, angle):
    a = np.asarray(axis, float) / np.linalg.norm(axis)
    s = math.sin(angle / 2)
    return (float(a[0] * s), float(a[1] * s), float(a[2] * s), float(math.cos(angle / 2)))


def _quat_mul(q1, q2):
    x1, y1, z1, w1 = q1
    x2, y2, z2, w2 = q2
    return (w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2, w1 * y2 - x1 * z2 + y1 * w2 + z1 * x2,
            w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2, w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2)


def _quat_zy(yaw, pitch):
    return _quat_mul(_quat_axis((0, 0, 1), yaw), _quat_axis((0, 1, 0), pitch))


# ----------------------------------------------------------------------------- meshes

def _pybullet_data_path() -> str | None:
    try:
        import pybullet_data  # small pure-python package: no pybullet import
    except ImportError:
        return None
    return pybullet_data.getDataPath()


@functools.lru_cache(maxsize=4096)
def _obj_extent(path: str) -> tuple[np.ndarray, np.ndarray]:
    vs = []
    with open(path) as f:
        for line in f:
            if line.startswith("v "):
                vs.append([float(t) for t in line.split()[1:4]])
    v = np.asarray(vs)
    return v.min(axis=0), v.max(axis=0)


def _mesh_spec(split, family, seed, path, rng, material, rgba, target_range=(0.04, 0.075), up_axis="z"):
    lo, hi = _obj_extent(path)
    ext = hi - lo
    if up_axis == "y":  # Y-up mesh: rotate +90 deg about x so mesh +y becomes +z
        q = _quat_axis((1, 0, 0), math.pi / 2)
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
    return _spec(split, family, seed, material, parts, dims, _mass(vol, 500), rgba, friction=0.8, upright_prob=0.5)


def _blob_path(i: int) -> str:
    return os.path.join(_pybullet_data_path(), "random_urdfs", f"{i:03d}", f"{i:03d}.obj")


def _mesh_ok(path: str) -> bool:
    """A mesh with finite vertices and a non-degenerate extent (some random_urdfs hold NaNs)."""
    if not os.path.exists(path):
        return False
    lo, hi = _obj_extent(path)
    return bool(np.all(np.isfinite(lo)) and np.all(np.isfinite(hi)) and np.all(hi - lo > 1e-6))


def _blob(split, seed, rng):
    path = _blob_path(seed)
    if not _mesh_ok(path):
        raise ValueError(f"random_urdfs mesh {seed:03d} is degenerate")
    return _mesh_spec(split, "blob", seed, path, rng, "plastic", _vivid(rng))


FAMILIES = {
    "glass": _glass, "bottle": _bottle, "jar": _jar, "card_cover": _card_cover, "pen_holder": _pen_holder,
    "bowl": _bowl, "spoon": _spoon, "metal_cap": _metal_cap, "key": _key, "coin": _coin,
    "card": _card, "sheet": _sheet, "dice": _dice, "battery": _battery, "eraser": _eraser,
    "box": _box, "can": _can,
}
# The 24 unseen test objects (paper: 24 household items): (family, count).
TEST_COMPOSITION = (
    ("glass", 2), ("bottle", 2), ("jar", 2), ("card_cover", 1), ("pen_holder", 1),
    ("bowl", 2), ("spoon", 2), ("metal_cap", 2), ("key", 2), ("coin", 2),
    ("card", 1), ("sheet", 1), ("dice", 1), ("battery", 1), ("box", 1), ("blob", 1),
)
TRAIN_PER_FAMILY = 24
TRAIN_BLOBS = 48  # random_urdfs 000..899 (a seeded subset), test uses 900..999
TEST_SEED_BASE = 100_000


def make_object(family: str, seed: int, split: str) -> ObjectSpec:
    """The object of a family for a generator seed (deterministic)."""
    fam_index = sorted([*FAMILIES, "blob", "duck", "mug"]).index(family)
    rng = np.random.default_rng([fam_index, int(seed), 0x0F5C])
    if family == "blob":
        return _blob(split, seed, rng)
    if family in ("duck", "mug"):
        root = _pybullet_data_path()
        path = os.path.join(root, "duck_vhacd.obj" if family == "duck" else os.path.join("objects", "mug.obj"))
        up = "y" if family == "duck" else "z"
        rgba = (0.95, 0.85, 0.2, 1.0) if family == "duck" else _vivid(rng)
        return _mesh_spec(split, family, seed, path, rng, "plastic" if family == "duck" else "ceramic",
                          rgba, target_range=(0.05, 0.075), up_axis=up)
    return FAMILIES[family](split, seed, rng)


@functools.lru_cache(maxsize=4)
def _library(split: str) -> tuple[ObjectSpec, ...]:
    specs: list[ObjectSpec] = []
    have_meshes = _pybullet_data_path() is not None
    if split == "train":
        for fam in FAMILIES:
            specs += [make_object(fam, s, "train") for s in range(TRAIN_PER_FAMILY)]
        if have_meshes:
            rng = np.random.default_rng(20240601)
            ok = [i for i in range(900) if _mesh_ok(_blob_path(i))]
            for mid in sorted(rng.choice(ok, TRAIN_BLOBS, replace=False).tolist()):
                specs.append(make_object("blob", int(mid), "train"))
            specs += [make_object("duck", s, "train") for s in range(4)]
            specs += [make_object("mug", s, "train") for s in range(4)]
    elif split == "test":
        k = 0
        for fam, n in TEST_COMPOSITION:
            for _ in range(n):
                if fam == "blob":
                    seed = next((i for i in range(900 + k, 1000) if _mesh_ok(_blob_path(i))), None) \
                        if have_meshes else None
                    if seed is None:
                        specs.append(make_object("box", TEST_SEED_BASE + k, "test"))
                    else:
                        specs.append(make_object("blob", seed, "test"))
                else:
                    specs.append(make_object(fam, TEST_SEED_BASE + k, "test"))
                k += 1
    else:
        raise ValueError(f"split must be 'train' or 'test', got {split!r}")
    return tuple(specs)


def object_library(split: str) -> list[ObjectSpec]:
    """All objects of a split ("train" or "test"), deterministic; the test split has 24 objects."""
    return list(_library(split))


def objects_by_category(specs, category: str) -> list[ObjectSpec]:
    if category not in CATEGORIES:
        raise ValueError(f"category must be one of {CATEGORIES}, got {category!r}")
    return [s for s in specs if category in s.categories]


def sample_objects(specs, rng: np.random.Generator, k: int = 1) -> list[ObjectSpec]:
    """k objects: a family uniformly at random, then an object of it (families weigh equally)."""
    fams = sorted({s.family for s in specs})
    out = []
    for _ in range(k):
        fam = fams[int(rng.integers(len(fams)))]
        pool = [s for s in specs if s.family == fam]
        out.append(pool[int(rng.integers(len(pool)))])
    return out
