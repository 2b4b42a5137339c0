"""Graspable objects of the simulation (public API: import from `fsg.sim.objects`): procedural
families, their materials and the fixed train / test / holdout split. Units: metres, kilograms;
body frame: origin at the centre of the bounding box of the canonical (upright) pose, z up.

Modules: `spec` (ObjectSpec, Part, categories), `materials` (optical class and density),
`parts` (part geometry and masses), `colours`; the families by optical class: `transparent`,
`metal` (specular), `diffuse` (flat, small and opaque), `mesh_families` (pybullet_data meshes,
read by `meshes`); `library` (the families' registry, the split and sampling).
"""

from .library import (
    FAMILIES,
    HOLDOUT_FAMILIES,
    HOLDOUT_PER_FAMILY,
    HOLDOUT_SEED_BASE,
    MESH_FAMILIES,
    SPLITS,
    TEST_COMPOSITION,
    TEST_SEED_BASE,
    TRAIN_BLOBS,
    TRAIN_PER_FAMILY,
    make_object,
    object_library,
    objects_by_category,
    sample_objects,
)
from .materials import MATERIAL_DENSITY, MATERIALS, optical_class
from .meshes import read_obj
from .spec import CATEGORIES, FLAT_MAX_HEIGHT_M, MAX_GRASP_DIM_M, MAX_PARTS, SMALL_MAX_DIM_M, ObjectSpec, Part

__all__ = [
    "FAMILIES", "HOLDOUT_FAMILIES", "HOLDOUT_PER_FAMILY", "HOLDOUT_SEED_BASE", "MESH_FAMILIES", "SPLITS",
    "TEST_COMPOSITION", "TEST_SEED_BASE", "TRAIN_BLOBS", "TRAIN_PER_FAMILY", "make_object", "object_library",
    "objects_by_category", "sample_objects", "MATERIAL_DENSITY", "MATERIALS", "optical_class", "read_obj",
    "CATEGORIES", "FLAT_MAX_HEIGHT_M", "MAX_GRASP_DIM_M", "MAX_PARTS", "SMALL_MAX_DIM_M", "ObjectSpec", "Part",
]
