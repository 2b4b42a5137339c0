"""The families' registry, the fixed train / test / holdout split and sampling.

Families (paper Sec. IV: transparent, specular, flat < 10 mm and small household items, plus
ordinary opaque objects; several attributes allowed):

    transparent: glass, bottle, jar, card_cover (flat), pen_holder (transparent + specular rim)
    specular:    bowl, spoon, metal_cap, key (flat + small), coin (flat + small)
    flat:        card, sheet, coin, key, card_cover
    small:       dice, battery, eraser, metal_cap, coin
    opaque:      box, can, blob (pybullet_data random_urdfs meshes), duck / mug meshes

and those of session 4 (docs/sim.md). Split: `object_library("train")`, `("test")` and
`("holdout")` are deterministic. Train objects use generator seeds 0..N-1 of each family and the
random_urdfs meshes 000-899; the 24 test objects (as in the paper) use seeds >= 100000 and meshes
900-999, so no seed or shape id is shared.
"""

from __future__ import annotations

import functools

import numpy as np

from . import diffuse, mesh_families, metal, transparent
from .meshes import blob_path, mesh_ok, pybullet_data_path
from .spec import CATEGORIES, ObjectSpec

FAMILIES = {  # the procedural families, in the order of the train library (keep it: the library follows it)
    "glass": transparent.glass, "bottle": transparent.bottle, "jar": transparent.jar,
    "card_cover": transparent.card_cover, "pen_holder": transparent.pen_holder,
    "bowl": metal.bowl, "spoon": metal.spoon, "metal_cap": metal.metal_cap, "key": metal.key, "coin": metal.coin,
    "card": diffuse.card, "sheet": diffuse.sheet, "dice": diffuse.dice, "battery": diffuse.battery,
    "eraser": diffuse.eraser, "box": diffuse.box, "can": diffuse.can,
    # session 4: more shapes per class, standing and lying
    "tube": transparent.tube, "lid": transparent.lid, "tinted_bottle": transparent.tinted_bottle,
    "tall_bottle": transparent.tall_bottle, "stem_glass": transparent.stem_glass, "clear_box": transparent.clear_box,
    "fork": metal.fork, "knife": metal.knife, "wrench": metal.wrench, "foil": metal.foil,
    "crown_cap": metal.crown_cap, "metal_can": metal.metal_can,
    "plate": diffuse.plate, "folded_card": diffuse.folded_card,
    "nut": metal.nut, "screw": metal.screw, "button": diffuse.button,
    "tall_box": diffuse.tall_box, "cup": diffuse.cup,
}
MESH_FAMILIES = ("blob", "duck", "mug")
MESH_GENERATORS = {"blob": mesh_families.blob, "duck": mesh_families.duck, "mug": mesh_families.mug}
_GENERATORS = {**FAMILIES, **MESH_GENERATORS}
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
    return _GENERATORS[family](split, seed, rng)


@functools.lru_cache(maxsize=4)
def _library(split: str) -> tuple[ObjectSpec, ...]:
    specs: list[ObjectSpec] = []
    have_meshes = pybullet_data_path() is not None
    if split == "train":
        for fam in FAMILIES:
            if fam not in HOLDOUT_FAMILIES:
                specs += [make_object(fam, s, "train") for s in range(TRAIN_PER_FAMILY)]
        if have_meshes:
            rng = np.random.default_rng(20240601)
            ok = [i for i in range(900) if mesh_ok(blob_path(i))]
            for mid in sorted(rng.choice(ok, TRAIN_BLOBS, replace=False).tolist()):
                specs.append(make_object("blob", int(mid), "train"))
            specs += [make_object("duck", s, "train") for s in range(4)]
            specs += [make_object("mug", s, "train") for s in range(4)]
    elif split == "test":
        k = 0
        for fam, n in TEST_COMPOSITION:
            for _ in range(n):
                if fam == "blob":
                    seed = next((i for i in range(900 + k, 1000) if mesh_ok(blob_path(i))), None) \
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
