"""The object library: fixed train / test / holdout splits, categories, graspable sizes, settling."""

from fsg.sim.objects import CATEGORIES, MAX_GRASP_DIM_M, TEST_COMPOSITION, make_object, object_library


def test_test_split_has_24_objects_covering_all_categories():
    test = object_library("test")
    assert len(test) == 24
    cats = set().union(*(s.categories for s in test))
    assert cats == set(CATEGORIES)
    # several objects with multiple attributes (flat + specular, transparent + specular...)
    assert sum(len(s.categories) > 1 for s in test) >= 5


def test_train_and_test_never_share_shape_id_or_seed():
    train, test = object_library("train"), object_library("test")
    assert len(train) >= 200
    assert not {s.shape_id for s in train} & {s.shape_id for s in test}
    assert not {(s.family, s.seed) for s in train} & {(s.family, s.seed) for s in test}
    assert not {s.seed for s in train} & {s.seed for s in test}
    assert all(s.split == "train" for s in train) and all(s.split == "test" for s in test)
    # every family of the test split is also trained on (unseen objects, seen families)
    assert {s.family for s in test} <= {s.family for s in train}


def test_library_is_deterministic_and_graspable():
    a = make_object("glass", 3, "train")
    b = make_object("glass", 3, "train")
    assert a == b
    for s in object_library("train") + object_library("test"):
        assert min(s.dims[0], s.dims[1]) <= MAX_GRASP_DIM_M + 1e-9, s.shape_id
        assert s.mass > 0 and s.friction > 0
        assert s.categories and s.categories <= set(CATEGORIES)
        if "flat" in s.categories:
            assert s.height_m < 0.010


def test_unknown_split_is_a_clear_error():
    import pytest

    with pytest.raises(ValueError, match="split"):
        object_library("validation")


# ----------------------------------------------------------------------------- session-4 families

# family -> (categories every object has, categories an object may have in addition)
INTENDED = {
    "tube": ({"transparent"}, {"flat"}),
    "lid": ({"transparent", "flat"}, {"small"}),
    "tinted_bottle": ({"transparent"}, set()),
    "tall_bottle": ({"transparent"}, set()),
    "stem_glass": ({"transparent"}, set()),
    "clear_box": ({"transparent"}, set()),
    "fork": ({"specular"}, {"flat"}),
    "knife": ({"specular", "flat"}, set()),
    "wrench": ({"specular", "flat"}, set()),
    "foil": ({"specular"}, {"flat", "small"}),
    "crown_cap": ({"specular", "flat", "small"}, set()),
    "metal_can": ({"specular"}, set()),
    "plate": ({"flat"}, {"small"}),
    "folded_card": ({"flat"}, set()),
    "nut": ({"specular", "small"}, {"flat"}),
    "screw": ({"small"}, {"specular", "flat"}),
    "button": ({"flat", "small"}, set()),
    "tall_box": ({"opaque"}, set()),
    "cup": ({"opaque"}, set()),
}


def test_every_new_family_builds_with_its_categories_and_a_graspable_size():
    from fsg.sim.objects import FAMILIES, MAX_PARTS

    assert set(INTENDED) <= set(FAMILIES)
    for fam, (always, maybe) in INTENDED.items():
        for seed in range(40):
            s = make_object(fam, seed, "train")
            assert always <= s.categories <= always | maybe, (s.shape_id, s.categories)
            assert 0.005 - 1e-9 <= min(s.dims[:2]) <= MAX_GRASP_DIM_M + 1e-9, (s.shape_id, s.dims)
            assert 0.001 <= s.height_m <= 0.18 + 1e-9, (s.shape_id, s.dims)
            assert 0.005 <= s.mass <= 0.3 and len(s.parts) <= MAX_PARTS, s.shape_id
            assert 0.0 <= s.upright_prob <= 1.0


def test_old_objects_keep_their_seed_streams():
    # adding families must not move the objects (and data) of the existing ones
    glass = make_object("glass", 100_000, "test")
    assert abs(glass.dims[2] - 0.103513) < 1e-6 and abs(glass.mass - 0.084351) < 1e-6
    assert abs(make_object("bowl", 3, "train").dims[0] - 0.0785) < 1e-6
    assert [s.family for s in object_library("test")] == [f for f, n in TEST_COMPOSITION for _ in range(n)]


def test_holdout_families_are_never_trained_and_cover_every_class():
    from fsg.sim.objects import HOLDOUT_FAMILIES, HOLDOUT_PER_FAMILY, TEST_SEED_BASE

    train, test, holdout = object_library("train"), object_library("test"), object_library("holdout")
    held = set(HOLDOUT_FAMILIES)
    assert not held & {s.family for s in train} and not held & {s.family for s in test}
    assert [s.family for s in holdout] == [f for f in HOLDOUT_FAMILIES for _ in range(HOLDOUT_PER_FAMILY)]
    assert all(s.split == "holdout" and s.seed >= TEST_SEED_BASE for s in holdout)
    assert len({s.shape_id for s in holdout}) == len(holdout)
    assert not {s.seed for s in holdout} & ({s.seed for s in train} | {s.seed for s in test})
    assert set().union(*(s.categories for s in holdout)) == set(CATEGORIES)
    for c in CATEGORIES:  # each class keeps >= 2 families trained on (every object of them in the class)
        fams = {f for f in {s.family for s in train} if all(c in s.categories for s in train if s.family == f)}
        assert len(fams) >= 2, (c, fams)


def test_new_objects_settle_at_rest_on_the_table(world):
    """Real PyBullet: a lying tube, a tall bottle, foil, a fork, a nut and a cup, each dropped by
    `spawn`, rest on the table without sinking in and stay put for another second."""
    import numpy as np
    import pybullet as pb

    for fam, seed in (("tube", 1), ("tall_bottle", 2), ("foil", 3), ("fork", 0), ("nut", 5), ("cup", 1)):
        spec = make_object(fam, seed, "train")
        world.reset()
        (b,) = world.spawn([spec], np.random.default_rng(seed))
        p0, _ = world.object_pose(b)
        world.step(240)
        p1, _ = world.object_pose(b)
        contacts = pb.getContactPoints(b, world.table_id, physicsClientId=world.client)
        assert contacts, f"{spec.shape_id} does not touch the table"
        assert min(c[8] for c in contacts) > -0.002, f"{spec.shape_id} sinks into the table"
        assert np.linalg.norm(np.subtract(p1, p0)) < 0.002, f"{spec.shape_id} still moves"
        assert abs(p1[0]) <= 0.18 and abs(p1[1]) <= 0.18
