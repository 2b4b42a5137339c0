"""`ObjectSpec`: a graspable object (parts, material, physics, drop pose) and its categories.

Units: metres, kilograms. Body frame: origin at the centre of the bounding box of the canonical
(upright) pose, z up. Categories (`ObjectSpec.categories`, any of CATEGORIES) follow from geometry
and material: "transparent" / "specular" from the material's optical class, "flat" when the
canonical height is < 10 mm, "small" when the largest dimension is <= 40 mm, "opaque" for a
diffuse material that is neither flat nor small (the ordinary objects a depth camera sees well).
Every object fits a two-finger hand of 0.10 m opening: at least one horizontal dimension of its
canonical pose is <= 0.08 m (`make_spec` checks it).
"""

from __future__ import annotations

from dataclasses import dataclass, field

from .materials import optical_class

CATEGORIES = ("transparent", "specular", "flat", "small", "opaque")
FLAT_MAX_HEIGHT_M = 0.010
SMALL_MAX_DIM_M = 0.040
MAX_GRASP_DIM_M = 0.080
MAX_PARTS = 16  # pybullet's createVisualShapeArray crashes (segfault) on more shapes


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


def categories_of(material: str, dims) -> frozenset:
    """The categories (of CATEGORIES) of an object of `material` with canonical extents dims (m)."""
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


def make_spec(split, family, seed, material, parts, dims, mass, rgba, friction=0.8, upright_prob=1.0,
              extra_categories=()) -> ObjectSpec:
    """The ObjectSpec of a family's object (dims m, mass kg, rgba 0..1), its shape id
    "<split>/<family>/<seed>" and categories from material and dims; ValueError when no horizontal
    dimension fits the hand (MAX_GRASP_DIM_M) or it has more than MAX_PARTS parts."""
    dims = tuple(float(d) for d in dims)
    if min(dims[0], dims[1]) > MAX_GRASP_DIM_M + 1e-9:
        raise ValueError(f"{family}/{seed}: no horizontal dimension <= {MAX_GRASP_DIM_M} m: {dims}")
    if len(parts) > MAX_PARTS:
        raise ValueError(f"{family}/{seed}: {len(parts)} parts, at most {MAX_PARTS}")
    cats = categories_of(material, dims) | frozenset(extra_categories)
    return ObjectSpec(
        shape_id=f"{split}/{family}/{seed:06d}", family=family, categories=cats, material=material,
        dims=dims, height_m=dims[2], mass=float(mass), rgba=tuple(float(c) for c in rgba),
        friction=float(friction), parts=tuple(parts), seed=int(seed), split=split,
        upright_prob=float(upright_prob))


def pick(rng, options):
    """One of `options`, uniformly, drawn from rng."""
    return options[int(rng.integers(len(options)))]
