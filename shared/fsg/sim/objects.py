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
MAX_PARTS = 16  # pybullet's createVisualShapeArray crashes (segfault) on more shapes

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


# material name -> density of the solid material, kg/m^3 (user meshes without a mass, plates)
MATERIAL_DENSITY: dict[str, float] = {
    "glass": 2500, "clear_plastic": 1200, "steel": 7850, "chrome": 7850, "brass": 8500, "aluminium": 2700,
    "plastic": 1100, "paper": 800, "wood": 600, "ceramic": 2300, "rubber": 1200, "cardboard": 700,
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
    if len(parts) > MAX_PARTS:
        raise ValueError(f"{family}/{seed}: {len(parts)} parts, at most {MAX_PARTS}")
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
    parts += _ring(n, r * 0.85, (t / 2, seg / 2, h / 2 / math.cos(flare)), tilt=flare)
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


def _rotmat(q) -> np.ndarray:
    """3 x 3 rotation matrix of a quaternion (x, y, z, w)."""
    x, y, z, w = q
    return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                     [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                     [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]])


# ----------------------------------------------------------------------------- part geometry

def _ring(n, rc, half, z=0.0, tilt=0.0) -> list[Part]:
    """n boxes (half extents `half`: radial, tangential, vertical) on a circle of radius rc (m)
    about the body z axis at height z, each leaning outwards by `tilt` rad: a wall, rim or hex."""
    out = []
    for k in range(n):
        a = 2 * math.pi * k / n
        out.append(Part("box", half, (rc * math.cos(a), rc * math.sin(a), z), _quat_zy(a, -tilt)))
    return out


def _rotate_parts(parts, q, pivot=(0.0, 0.0, 0.0)) -> list[Part]:
    """The parts rotated by quaternion q (x, y, z, w) about `pivot` (body frame, m)."""
    R, c = _rotmat(q), np.asarray(pivot, float)
    return [Part(p.kind, p.size, tuple(float(v) for v in R @ (np.asarray(p.pos) - c) + c),
                 _quat_mul(q, p.quat), p.mesh) for p in parts]


def _part_points(p: Part) -> np.ndarray:
    """Points (N, 3) whose bounding box is the part's, in the body frame (m)."""
    R = _rotmat(p.quat)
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
        local = _obj_vertices(p.mesh) * np.asarray(p.size)
    else:
        raise ValueError(f"unknown part kind {p.kind!r}")
    return local @ R.T + np.asarray(p.pos)


def _assemble(parts) -> tuple[tuple[Part, ...], tuple[float, float, float]]:
    """Shift the parts so that the body origin is the centre of their bounding box; returns the
    shifted parts and the box extents (x, y, z), metres (the canonical pose's `dims`)."""
    pts = np.concatenate([_part_points(p) for p in parts])
    lo, hi = pts.min(axis=0), pts.max(axis=0)
    c = (lo + hi) / 2
    out = tuple(Part(p.kind, p.size, tuple(float(v) for v in np.asarray(p.pos) - c), p.quat, p.mesh) for p in parts)
    return out, tuple(float(d) for d in hi - lo)


def _shell_mass(r, h, wall, density):
    """Mass (kg) of an open cylindrical shell: radius r, height h, wall thickness (m), floor included."""
    return _mass((2 * math.pi * r * h + math.pi * r * r) * wall, density)


def _lying(parts):
    """Parts built along z, turned to lie along x (rotation of +90 deg about y)."""
    return _rotate_parts(parts, _quat_axis((0, 1, 0), math.pi / 2))


def _pick(rng, options):
    return options[int(rng.integers(len(options)))]


# ----------------------------------------------------------------------------- families (session 4)
# Families over the range the soft hand takes (object 5-80 mm across the jaws, 1-180 mm high),
# standing and lying. Each is built in any frame and centred by `_assemble`.

def _tube(split, seed, rng):
    """Transparent test / sample tube, 5-20 mm across, 50-150 mm long; a round-bottom tube and
    most flat-foot ones lie (canonical pose along x), the others stand."""
    r = rng.uniform(0.0025, 0.010)
    h = rng.uniform(0.05, 0.15)
    round_bottom = rng.uniform() < 0.5
    parts = [Part("cylinder", (r, h - (r if round_bottom else 0.0)), (0, 0, r / 2 if round_bottom else 0.0)),
             Part("cylinder", (r + 0.0007, 0.002), (0, 0, h / 2 - 0.001))]  # lip at the open end
    if round_bottom:
        parts.append(Part("sphere", (r,), (0, 0, -h / 2 + r)))
    lying = round_bottom or rng.uniform() < 0.6 or h > 12 * r
    parts, dims = _assemble(_lying(parts) if lying else parts)
    mat = _pick(rng, ("glass", "clear_plastic"))
    return _spec(split, "tube", seed, mat, parts, dims, _shell_mass(r, h, 0.0008, 2500), _glass_rgba(rng),
                 friction=0.6, upright_prob=1.0 if lying else 0.8)


def _lid(split, seed, rng):
    """Clear plastic lid: a disc 30-77 mm across, 1.2-2 mm thick, with a 3-8 mm rim."""
    r = rng.uniform(0.015, 0.0385)
    t = rng.uniform(0.0012, 0.002)
    hr = rng.uniform(0.003, 0.008)
    tw, n = 0.0012, 12
    rc = r - tw / 2
    parts = [Part("cylinder", (r, t), (0, 0, hr - t / 2)),
             *_ring(n, rc, (tw / 2, rc * math.tan(math.pi / n) * 1.05, hr / 2), z=hr / 2)]
    parts, dims = _assemble(parts)
    return _spec(split, "lid", seed, "clear_plastic", parts, dims,
                 _mass(math.pi * r * r * t + 2 * math.pi * r * hr * tw, 1200), _glass_rgba(rng), friction=0.6,
                 upright_prob=0.8)


def _bottle_parts(r, hb, neck_r, neck_h, shoulder_h):
    """Body, shoulder and neck cylinders of a bottle standing on z (its base at z = 0)."""
    return [Part("cylinder", (r, hb), (0, 0, hb / 2)),
            Part("cylinder", (0.5 * (r + neck_r), shoulder_h), (0, 0, hb + shoulder_h / 2)),
            Part("cylinder", (neck_r, neck_h), (0, 0, hb + shoulder_h + neck_h / 2))]


def _tinted_bottle(split, seed, rng):
    """Amber, green, blue or brown glass bottle, 40-72 mm across, 110-180 mm high (lies 40%)."""
    r = rng.uniform(0.02, 0.036)
    hb = rng.uniform(0.07, 0.125)
    hs, hn = rng.uniform(0.012, 0.02), rng.uniform(0.025, 0.035)
    parts, dims = _assemble(_bottle_parts(r, hb, r * rng.uniform(0.35, 0.45), hn, hs))
    base = _pick(rng, ((0.55, 0.32, 0.08), (0.15, 0.45, 0.20), (0.15, 0.30, 0.60), (0.35, 0.22, 0.10)))
    rgba = _tint(rng, base, 0.05, alpha=float(rng.uniform(0.45, 0.7)))
    return _spec(split, "tinted_bottle", seed, "glass", parts, dims, _shell_mass(r, hb, 0.0015, 2500), rgba,
                 friction=0.6, upright_prob=0.6)


def _tall_bottle(split, seed, rng):
    """Clear PET water bottle, 50-80 mm across, 150-180 mm high (lies half the time)."""
    r = rng.uniform(0.025, 0.04)
    h = rng.uniform(0.15, 0.18)
    hs, hn = rng.uniform(0.02, 0.035), rng.uniform(0.018, 0.025)
    parts, dims = _assemble(_bottle_parts(r, h - hs - hn, rng.uniform(0.012, 0.015), hn, hs))
    return _spec(split, "tall_bottle", seed, "clear_plastic", parts, dims, _shell_mass(r, h, 0.0005, 1380),
                 _glass_rgba(rng), friction=0.6, upright_prob=0.5)


def _stem_glass(split, seed, rng):
    """Wine glass: 5 mm foot disc, 8-12 mm stem, bowl 56-80 mm across; 95-165 mm high (lies 40%)."""
    rf, tf = rng.uniform(0.025, 0.035), 0.005
    rs, hs = rng.uniform(0.004, 0.006), rng.uniform(0.04, 0.08)
    rb, hb = rng.uniform(0.028, 0.04), rng.uniform(0.05, 0.08)
    parts = [Part("cylinder", (rf, tf), (0, 0, tf / 2)), Part("cylinder", (rs, hs), (0, 0, tf + hs / 2)),
             Part("cylinder", (rb * 0.6, hb * 0.3), (0, 0, tf + hs + hb * 0.15)),
             Part("cylinder", (rb, hb * 0.7), (0, 0, tf + hs + hb * 0.65))]
    parts, dims = _assemble(parts)
    mass = _shell_mass(rb, hb, 0.0012, 2500) + _mass(math.pi * (rf * rf * tf + rs * rs * hs), 2500)
    return _spec(split, "stem_glass", seed, "glass", parts, dims, mass, _glass_rgba(rng), friction=0.6,
                 upright_prob=0.6)


def _clear_box(split, seed, rng):
    """Clear plastic box (food container, case), 30-80 x 40-120 mm, 15-70 mm high."""
    lx, ly, lz = rng.uniform(0.03, 0.08), rng.uniform(0.04, 0.12), rng.uniform(0.015, 0.07)
    parts = (Part("box", (lx / 2, ly / 2, lz / 2)),)
    shell = 2 * (lx * ly + lx * lz + ly * lz) * 0.001
    return _spec(split, "clear_box", seed, "clear_plastic", parts, (lx, ly, lz), _mass(shell, 1200),
                 _glass_rgba(rng), friction=0.6, upright_prob=0.7)


def _flat_volume(parts) -> float:
    """Volume (m^3) of box / cylinder parts that do not overlap much (cutlery, tools)."""
    return float(sum(8 * np.prod(p.size) if p.kind == "box" else math.pi * p.size[0] ** 2 * p.size[1]
                     for p in parts))


def _metal(rng, kinds=("steel", "chrome")):
    kind = _pick(rng, kinds)
    return kind, _metal_rgba(rng, kind)


def _fork(split, seed, rng):
    """Steel fork lying flat, 140-190 mm long, 18-26 mm across the tines, 2-3.5 mm thick, its head
    bent up 4-10 deg: 6-15 mm high (specular; flat when < 10 mm)."""
    L = rng.uniform(0.14, 0.19)
    wh, t = rng.uniform(0.008, 0.014), rng.uniform(0.002, 0.0035)
    wt, lt = rng.uniform(0.018, 0.026), 0.3 * L
    lh, ln, lb = 0.55 * L, 0.08 * L, 0.07 * L
    x_neck = lh + ln
    parts = [Part("box", (lh / 2, wh / 2, t / 2), (lh / 2, 0, 0)),
             Part("box", (ln / 2, 0.003, t / 2), (lh + ln / 2, 0, 0))]
    head = [Part("box", (lb / 2, wt / 2, t / 2), (x_neck + lb / 2, 0, 0))]
    for k in range(4):
        y = (-1.5 + k) * (wt - 0.0025) / 3
        head.append(Part("box", (lt / 2, 0.00125, t / 2), (x_neck + lb + lt / 2, y, 0)))
    bend = _quat_axis((0, 1, 0), -rng.uniform(math.radians(4), math.radians(10)))
    parts, dims = _assemble(parts + _rotate_parts(head, bend, (x_neck, 0, -t / 2)))
    kind, rgba = _metal(rng)
    return _spec(split, "fork", seed, kind, parts, dims, _mass(_flat_volume(parts), 7800), rgba, friction=0.5)


def _knife(split, seed, rng):
    """Table knife lying flat: 1.5-2.5 mm blade 14-22 mm wide with a round tip, 6-10 mm handle;
    170-220 mm long (flat + specular)."""
    L = rng.uniform(0.17, 0.22)
    bw, bt = rng.uniform(0.014, 0.022), rng.uniform(0.0015, 0.0025)
    hw, ht = rng.uniform(0.012, 0.018), rng.uniform(0.006, 0.0095)
    lh, lb = 0.45 * L, 0.55 * L - bw / 2
    parts = [Part("box", (lh / 2, hw / 2, ht / 2), (lh / 2, 0, ht / 2)),
             Part("box", (lb / 2, bw / 2, bt / 2), (lh + lb / 2, 0, bt / 2)),
             Part("cylinder", (bw / 2, bt), (lh + lb, 0, bt / 2))]
    parts, dims = _assemble(parts)
    kind, rgba = _metal(rng)
    return _spec(split, "knife", seed, kind, parts, dims, _mass(_flat_volume(parts), 7800), rgba, friction=0.5)


def _wrench(split, seed, rng):
    """Combination spanner lying flat: 90-160 mm handle 10-16 mm wide, an open jaw at one end and a
    ring at the other (22-36 mm heads), 4-8 mm thick (flat + specular)."""
    lh, wh = rng.uniform(0.09, 0.16), rng.uniform(0.010, 0.016)
    t = rng.uniform(0.004, 0.007)
    d = rng.uniform(0.022, 0.036)  # head size
    tw = 0.3 * d  # wall of the heads
    parts = [Part("box", (lh / 2, wh / 2, t / 2))]
    x0 = -lh / 2 - d / 2  # open jaw: a back and two prongs
    parts += [Part("box", (tw / 2, d / 2, t / 2), (x0 + d / 2 - tw / 2, 0, 0)),
              Part("box", (d / 2 - tw / 2, tw / 2, t / 2), (x0 - tw / 2, d / 2 - tw / 2, 0)),
              Part("box", (d / 2 - tw / 2, tw / 2, t / 2), (x0 - tw / 2, -d / 2 + tw / 2, 0))]
    rc, n = d / 2 - tw / 2, 8
    ring = _ring(n, rc, (tw / 2, rc * math.tan(math.pi / n) * 1.1, t / 2))
    parts += [Part(p.kind, p.size, (p.pos[0] + lh / 2 + d / 2 - tw / 2, p.pos[1], p.pos[2]), p.quat) for p in ring]
    parts, dims = _assemble(parts)
    kind, rgba = _metal(rng, ("chrome", "steel"))
    return _spec(split, "wrench", seed, kind, parts, dims, _mass(_flat_volume(parts), 7850), rgba, friction=0.5)


def _foil(split, seed, rng):
    """Crumpled aluminium foil: 3-6 overlapping 1 mm patches tilted up to 6-26 deg (a crumple
    amplitude per object), 30-65 mm across, 4-25 mm high (specular; flat when < 10 mm high)."""
    parts = []
    amp = rng.uniform(0.1, 0.45)
    for _ in range(int(rng.integers(3, 7))):
        half = (rng.uniform(0.010, 0.022), rng.uniform(0.008, 0.018), 0.0005)
        pos = (rng.uniform(-0.01, 0.01), rng.uniform(-0.01, 0.01), rng.uniform(0.0, 0.01 * amp))
        tilt = _quat_mul(_quat_axis((1, 0, 0), rng.uniform(-amp, amp)), _quat_axis((0, 1, 0), rng.uniform(-amp, amp)))
        q = _quat_mul(_quat_axis((0, 0, 1), rng.uniform(-math.pi, math.pi)), tilt)
        parts.append(Part("box", half, pos, q))
    parts, dims = _assemble(parts)
    return _spec(split, "foil", seed, "aluminium", parts, dims, _mass(_flat_volume(parts) * 0.1, 2700),
                 _metal_rgba(rng, "aluminium"), friction=0.6)


def _crown_cap(split, seed, rng):
    """Crown bottle cap: a 25-32 mm disc with 15 crimped flutes, 5-7 mm high (specular, flat, small)."""
    r = rng.uniform(0.0125, 0.016)
    h = rng.uniform(0.005, 0.007)
    t, n = 0.001, 15
    parts = [Part("cylinder", (r, t), (0, 0, h - t / 2)),
             *_ring(n, r - 0.0006, (0.0006, (r - 0.0006) * math.tan(math.pi / n) * 1.05, h / 2), z=h / 2,
                    tilt=math.radians(8))]
    parts, dims = _assemble(parts)
    kind, rgba = _metal(rng, ("steel", "aluminium", "brass"))
    return _spec(split, "crown_cap", seed, kind, parts, dims, _mass(math.pi * r * r * t * 2, 7800), rgba,
                 friction=0.5, upright_prob=0.6)


def _metal_can(split, seed, rng):
    """Aluminium drink can (standard, slim or tall): 52-68 mm across, 95-170 mm high (lies 40%)."""
    r, h = _pick(rng, ((0.033, rng.uniform(0.095, 0.125)), (0.0265, rng.uniform(0.12, 0.145)),
                       (0.033, rng.uniform(0.15, 0.17))))
    r += rng.uniform(-0.001, 0.001)
    e = 0.006
    parts, dims = _assemble([Part("cylinder", (r * 0.88, e), (0, 0, e / 2)),
                             Part("cylinder", (r, h - 2 * e), (0, 0, h / 2)),
                             Part("cylinder", (r * 0.85, e), (0, 0, h - e / 2))])
    return _spec(split, "metal_can", seed, "aluminium", parts, dims, _shell_mass(r, h, 0.0005, 2700),
                 _metal_rgba(rng, "aluminium"), friction=0.5, upright_prob=0.6)


def _plate(split, seed, rng):
    """Thin plate: a round coaster 40-80 mm or a 40-80 x 50-120 mm tile, 2-8 mm thick (flat)."""
    t = rng.uniform(0.002, 0.008)
    mat = _pick(rng, ("wood", "ceramic", "plastic", "cardboard"))
    if rng.uniform() < 0.5:
        r = rng.uniform(0.02, 0.04)
        parts, dims, vol = (Part("cylinder", (r, t)),), (2 * r, 2 * r, t), math.pi * r * r * t
    else:
        lx, ly = rng.uniform(0.04, 0.08), rng.uniform(0.05, 0.12)
        parts, dims, vol = (Part("box", (lx / 2, ly / 2, t / 2)),), (lx, ly, t), lx * ly * t
    return _spec(split, "plate", seed, mat, parts, dims, _mass(vol, MATERIAL_DENSITY[mat]), _vivid(rng), friction=0.7)


def _folded_card(split, seed, rng):
    """Folded card lying as a low tent: two 25-45 mm panels, 50-80 mm long, 0.8-1.2 mm thick,
    rising to 2-9.5 mm at the fold (flat)."""
    w, ln = rng.uniform(0.025, 0.045), rng.uniform(0.05, 0.08)
    t = rng.uniform(0.0008, 0.0012)
    a = rng.uniform(math.radians(3), math.asin(0.0085 / w))
    parts = []
    for s in (1, -1):
        q = _quat_axis((0, 1, 0), s * a)
        parts.append(Part("box", (w / 2, ln / 2, t / 2), (s * w / 2 * math.cos(a), 0, -w / 2 * math.sin(a)), q))
    parts, dims = _assemble(parts)
    mat = _pick(rng, ("paper", "cardboard"))
    return _spec(split, "folded_card", seed, mat, parts, dims, _mass(2 * w * ln * t, 800), _vivid(rng), friction=0.7)


def _nut(split, seed, rng):
    """Hex nut: 8-24 mm across the flats, 3.5-12 mm thick, a hole of half its size (specular, small)."""
    s = rng.uniform(0.008, 0.024)
    h = rng.uniform(0.0035, min(0.012, 0.8 * s))
    rh = 0.25 * s
    tw = s / 2 - rh
    parts, dims = _assemble(_ring(6, (s / 2 + rh) / 2, (tw / 2, s / 2 * math.tan(math.pi / 6), h / 2)))
    kind, rgba = _metal(rng, ("steel", "steel", "brass"))
    area = 2 * math.sqrt(3) * (s / 2) ** 2 - math.pi * rh * rh
    return _spec(split, "nut", seed, kind, parts, dims, _mass(area * h, 7850), rgba, friction=0.5,
                 upright_prob=0.85)


def _screw(split, seed, rng):
    """Screw or bolt lying: 3-6 mm shaft 12-36 mm long, a head of 2-2.6 times its diameter
    (small; steel or brass is specular, nylon diffuse; flat when the head is < 10 mm)."""
    r, ln = rng.uniform(0.0015, 0.003), rng.uniform(0.012, 0.036)
    rh, th = r * rng.uniform(2.0, 2.6), rng.uniform(0.0015, 0.003)
    parts, dims = _assemble(_lying([Part("cylinder", (r, ln), (0, 0, ln / 2)),
                                    Part("cylinder", (rh, th), (0, 0, ln + th / 2))]))
    mat = _pick(rng, ("steel", "steel", "brass", "plastic"))
    rgba = _vivid(rng) if mat == "plastic" else _metal_rgba(rng, mat)
    return _spec(split, "screw", seed, mat, parts, dims, _mass(_flat_volume(parts), 7850 if mat != "plastic" else 1150),
                 rgba, friction=0.6)


def _button(split, seed, rng):
    """Plastic button: a disc 12-30 mm across, 2-4 mm thick (small, flat)."""
    r, t = rng.uniform(0.006, 0.015), rng.uniform(0.002, 0.004)
    return _spec(split, "button", seed, "plastic", (Part("cylinder", (r, t)),), (2 * r, 2 * r, t),
                 _mass(math.pi * r * r * t, 1150), _vivid(rng), friction=0.7)


def _tall_box(split, seed, rng):
    """Tall carton (tea, toothpaste, cereal bar box): 30-70 x 40-90 mm, 100-180 mm high (lies 60%)."""
    lx, ly, lz = rng.uniform(0.03, 0.07), rng.uniform(0.04, 0.09), rng.uniform(0.10, 0.18)
    mat = _pick(rng, ("cardboard", "cardboard", "plastic"))
    return _spec(split, "tall_box", seed, mat, (Part("box", (lx / 2, ly / 2, lz / 2)),), (lx, ly, lz),
                 _mass(lx * ly * lz, 250), _vivid(rng), friction=0.8, upright_prob=0.4)


def _cup(split, seed, rng):
    """Cup with a handle: 56-76 mm across (plus the handle), 60-100 mm high, 5 mm walls (thinner
    ones let a dropped object tunnel in and lock), opaque."""
    r, h = rng.uniform(0.028, 0.038), rng.uniform(0.06, 0.10)
    tw, tf, n = 0.005, 0.005, 12
    rc = r - tw / 2
    hh = h * rng.uniform(0.45, 0.6)  # handle height
    parts = [Part("cylinder", (r - tw, tf), (0, 0, tf / 2)),
             *_ring(n, rc, (tw / 2, rc * math.tan(math.pi / n) * 1.05, h / 2), z=h / 2),
             Part("box", (0.004, 0.005, hh / 2), (r + 0.012, 0, h * 0.55)),
             Part("box", (0.007, 0.005, 0.003), (r + 0.005, 0, h * 0.55 + hh / 2 - 0.003)),
             Part("box", (0.007, 0.005, 0.003), (r + 0.005, 0, h * 0.55 - hh / 2 + 0.003))]
    parts, dims = _assemble(parts)
    mat = _pick(rng, ("ceramic", "ceramic", "plastic"))
    return _spec(split, "cup", seed, mat, parts, dims, _shell_mass(r, h, 0.0035, 2300 if mat == "ceramic" else 1100),
                 _vivid(rng), friction=0.8, upright_prob=0.8)


# ----------------------------------------------------------------------------- meshes

def _pybullet_data_path() -> str | None:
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
def _obj_vertices(path: str) -> np.ndarray:
    """The vertices (N, 3) of an OBJ file, in its own units (read-only array)."""
    v = read_obj(path)[0]
    v.setflags(write=False)
    return v


def _obj_extent(path: str) -> tuple[np.ndarray, np.ndarray]:
    v = _obj_vertices(path)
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
    # session 4: more shapes per class, standing and lying
    "tube": _tube, "lid": _lid, "tinted_bottle": _tinted_bottle, "tall_bottle": _tall_bottle,
    "stem_glass": _stem_glass, "clear_box": _clear_box,
    "fork": _fork, "knife": _knife, "wrench": _wrench, "foil": _foil, "crown_cap": _crown_cap,
    "metal_can": _metal_can,
    "plate": _plate, "folded_card": _folded_card,
    "nut": _nut, "screw": _screw, "button": _button,
    "tall_box": _tall_box, "cup": _cup,
}
MESH_FAMILIES = ("blob", "duck", "mug")
# A family's generator seed stream is fixed by its index here: the first 20 (in sorted order) are
# those of the first library and keep their objects; append new families at the end only.
_SEED_ORDER = (
    "battery", "blob", "bottle", "bowl", "box", "can", "card", "card_cover", "coin", "dice", "duck", "eraser",
    "glass", "jar", "key", "metal_cap", "mug", "pen_holder", "sheet", "spoon",
    "tube", "lid", "tinted_bottle", "tall_bottle", "stem_glass", "clear_box", "fork", "knife", "wrench", "foil",
    "crown_cap", "metal_can", "plate", "folded_card", "nut", "screw", "button", "tall_box", "cup",
)
# The 24 unseen test objects (paper: 24 household items): (family, count).
TEST_COMPOSITION = (
    ("glass", 2), ("bottle", 2), ("jar", 2), ("card_cover", 1), ("pen_holder", 1),
    ("bowl", 2), ("spoon", 2), ("metal_cap", 2), ("key", 2), ("coin", 2),
    ("card", 1), ("sheet", 1), ("dice", 1), ("battery", 1), ("box", 1), ("blob", 1),
)
# Families never trained on (the out-of-distribution suite's "held-out families"): one shape per
# class that no trained family resembles closely, together covering all five classes, each class
# keeping >= 2 trained families: stem_glass (transparent), wrench (specular, flat), folded_card
# (flat), nut (small, specular, mostly flat), cup (opaque).
HOLDOUT_FAMILIES = ("stem_glass", "wrench", "folded_card", "nut", "cup")
HOLDOUT_PER_FAMILY = 4
TRAIN_PER_FAMILY = 24
TRAIN_BLOBS = 48  # random_urdfs 000..899 (a seeded subset), test uses 900..999
TEST_SEED_BASE = 100_000
HOLDOUT_SEED_BASE = TEST_SEED_BASE + 1000  # held-out objects: seeds 101000.. (test: 100000..100023)
SPLITS = ("train", "test", "holdout")


def make_object(family: str, seed: int, split: str) -> ObjectSpec:
    """The object of a family for a generator seed (deterministic)."""
    if family not in _SEED_ORDER:
        raise ValueError(f"unknown object family {family!r}; known: {sorted(_SEED_ORDER)}")
    rng = np.random.default_rng([_SEED_ORDER.index(family), int(seed), 0x0F5C])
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
            if fam not in HOLDOUT_FAMILIES:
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
    elif split == "holdout":
        for fam in HOLDOUT_FAMILIES:
            specs += [make_object(fam, HOLDOUT_SEED_BASE + k, "holdout") for k in range(HOLDOUT_PER_FAMILY)]
    else:
        raise ValueError(f"split must be one of {SPLITS}, got {split!r}")
    return tuple(specs)


def object_library(split: str) -> list[ObjectSpec]:
    """All objects of a split, deterministic: "train" (every family but HOLDOUT_FAMILIES, seeds
    0..23), "test" (the 24 unseen objects of TEST_COMPOSITION, trained families) or "holdout"
    (HOLDOUT_PER_FAMILY objects of each held-out family, seeds >= HOLDOUT_SEED_BASE)."""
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
