"""Fuzzy-depth sensor model fidelity on real rendered scenes (paper's problem, issue 3 numbers)."""

import numpy as np
import pytest
from fsg.sim.sensor import SensorConfig, fuzzy_depth
from fsg.sim.stats import highest_point

from .helpers import place, spec_of


def _errors(frame, b):
    m = frame.seg == b
    d, t = frame.depth[m], frame.depth_ideal[m]
    valid = d > 0
    err = np.abs(d - t)
    return m.sum(), (~valid).mean(), (valid & (err > 0.010)).mean(), (valid & (err <= 0.005)).mean()


@pytest.mark.parametrize("family", ["glass", "bottle", "bowl", "metal_cap"])
def test_transparent_and_specular_lose_or_corrupt_most_depth(world, family):
    bad = []
    for seed in range(2):
        b, fr = place(world, spec_of(family), seed=seed)
        n, miss, off, _ = _errors(fr, b)
        assert n > 100
        bad.append(miss + off)
    assert np.mean(bad) >= 0.5, (family, bad)


@pytest.mark.parametrize("family", ["box", "blob"])
def test_opaque_keeps_depth_within_5mm(world, family):
    within = []
    for seed in range(2):
        b, fr = place(world, spec_of(family), yaw=0.2 + seed, seed=seed)
        within.append(_errors(fr, b)[3])
    assert np.mean(within) >= 0.95, within


@pytest.mark.parametrize("family", ["card", "coin", "sheet"])
def test_flat_objects_blend_into_the_table(world, family):
    cfg = world.sensor_config
    b, fr = place(world, spec_of(family), seed=3)
    m = (fr.seg == b) & (fr.depth > 0)
    h = 1.0 - fr.depth[m]  # table depth is 1.0 m under the straight-down camera
    sigma = cfg.sigma_at(1.0)
    assert abs(float(np.median(h))) < 3 * sigma
    # the depth-only "highest point" does not find it reliably either
    hits = 0
    for seed in range(4):
        b, fr = place(world, spec_of(family), xy=(0.03 * seed - 0.05, 0.02), seed=10 + seed)
        x, y = highest_point(fr.depth)
        hits += int(np.any(fr.seg[max(0, y - 2):y + 3, max(0, x - 2):x + 3] == b))
    assert hits <= 2


def test_highest_point_finds_opaque_but_not_transparent(world):
    hits = {"box": 0, "glass": 0}
    for fam in hits:
        for seed in range(3):
            b, fr = place(world, spec_of(fam), xy=(0.04 * seed - 0.04, -0.03), seed=20 + seed)
            x, y = highest_point(fr.depth)
            hits[fam] += int(np.any(fr.seg[max(0, y - 2):y + 3, max(0, x - 2):x + 3] == b))
    assert hits["box"] == 3 and hits["glass"] <= 1


def test_noise_level_and_quantisation_on_the_table(world):
    b, fr = place(world, spec_of("box"), xy=(0.1, 0.1), seed=5)
    tbl = (fr.seg == -1) & (fr.depth > 0)
    err = fr.depth[tbl] - fr.depth_ideal[tbl]
    assert 0.001 < float(np.std(err)) < 0.004  # "a few mm at 1 m"
    q = np.round(fr.depth[tbl] / 0.001) * 0.001
    assert np.allclose(q, fr.depth[tbl], atol=1e-6)  # 1 mm depth units


def test_ideal_sensor_and_determinism(world):
    _, fr = place(world, spec_of("glass"), seed=1)
    mats = {b: world.object_spec(b).material for b in world.object_ids}
    ideal = fuzzy_depth(fr.depth_ideal, fr.seg, mats, np.random.default_rng(0), SensorConfig.ideal())
    assert np.array_equal(ideal, fr.depth_ideal)
    a = fuzzy_depth(fr.depth_ideal, fr.seg, mats, np.random.default_rng(4))
    b = fuzzy_depth(fr.depth_ideal, fr.seg, mats, np.random.default_rng(4))
    assert np.array_equal(a, b)


def test_bad_input_names_the_field():
    with pytest.raises(ValueError, match="seg"):
        fuzzy_depth(np.ones((4, 4), np.float32), np.zeros((3, 3), np.int32), {}, np.random.default_rng(0))
    with pytest.raises(ValueError, match="material"):
        fuzzy_depth(np.ones((4, 4), np.float32), np.zeros((4, 4), np.int32), {0: "unobtainium"},
                    np.random.default_rng(0))


def test_stereo_mode_sees_opaque_and_looks_through_glass():
    """The physically based mode (IR dot pattern pair + SGBM): depth emerges from matching."""
    from fsg.sim.scene import SimWorld

    with SimWorld(seed=0, sensor="stereo") as w:
        b, fr = place(w, spec_of("box"), seed=1)
        n, miss, off, within5 = _errors(fr, b)
        assert within5 >= 0.6 and miss + off <= 0.3
        tbl = (fr.seg == -1) & (fr.depth > 0)
        assert tbl.mean() > 0.8 and np.std(fr.depth[tbl] - fr.depth_ideal[tbl]) < 0.01
        b, fr = place(w, spec_of("glass"), seed=1)
        n, miss, off, _ = _errors(fr, b)
        assert miss + off >= 0.8  # the dots land on the table behind the glass
        left, right = w.last_ir_pair
        assert left.shape == right.shape == fr.depth.shape and left.dtype == np.uint8


def test_glass_that_returns_ir_shows_its_rim_in_stereo_depth():
    """StereoConfig.ir_glass_reflect (the randomised world draws it; the layout has 0): the glass
    surface returns a Fresnel share of the dots, so much of it reads above the table (a mix of
    the two disparities: something is there, at no exact depth) instead of the table behind."""
    from dataclasses import replace

    from fsg.sim.scene import SimWorld
    from fsg.sim.stereo import StereoConfig

    above = {}
    with SimWorld(seed=0, sensor="stereo") as w:
        for reflect in (0.0, 0.25):
            w.stereo_config = replace(StereoConfig(), ir_glass_reflect=reflect)
            b, fr = place(w, spec_of("glass"), seed=1)
            m = fr.seg == b
            d, table = fr.depth[m], w.table_depth_image()[m]
            above[reflect] = float(((d > 0) & (table - d > 0.005)).mean())
    assert above[0.0] < 0.15 and above[0.25] > 0.4, above


def test_glass_appearance_is_drawn_per_scene_and_the_layout_lies_inside():
    from fsg.sim.dataset_scene import scene_rng
    from fsg.sim.randomise import GLASS_IR_RANGES, GLASS_RANGES, draw_world
    from fsg.sim.sensor import SensorConfig
    from fsg.sim.stereo import StereoConfig

    draws = [draw_world(scene_rng(3, i), "mix") for i in range(30)]
    for d in draws:
        for k, (lo, hi) in GLASS_RANGES.items():
            assert lo <= d.sensor_params[k] <= hi
        assert (set(GLASS_IR_RANGES) <= set(d.sensor_params)) == (d.sensor == "stereo")
    assert len({d.sensor_params["transparent_alpha"] for d in draws}) == 30
    for k, (lo, hi) in GLASS_RANGES.items():
        assert lo <= getattr(SensorConfig(), k) <= hi
    for k, (lo, hi) in GLASS_IR_RANGES.items():
        assert lo <= getattr(StereoConfig(), k) <= hi
