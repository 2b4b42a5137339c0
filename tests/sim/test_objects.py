"""The object library: fixed train / test split, categories, graspable sizes."""

from fsg.sim.objects import CATEGORIES, MAX_GRASP_DIM_M, make_object, object_library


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
