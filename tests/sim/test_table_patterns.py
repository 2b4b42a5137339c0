"""Random-world table patterns (fsg.sim.table_patterns): drawn, recorded, reproducible, visible."""

import numpy as np
import pytest
from fsg.sim.dataset_scene import scene_rng
from fsg.sim.randomise import OOD_TABLE_KINDS, WorldDraw, draw_world
from fsg.sim.rgb_compositing import table_texture
from fsg.sim.table_patterns import TABLE_PATTERNS, apply_pattern, random_colour

SHAPE = (120, 160)


@pytest.mark.parametrize("pattern", sorted(set(TABLE_PATTERNS) - {"plain"}))
def test_each_pattern_paints_edges_and_is_reproducible_from_the_seed(pattern):
    plain = table_texture(SHAPE, (0.5, 0.5, 0.5), 7, "grey")
    a = table_texture(SHAPE, (0.5, 0.5, 0.5), 7, "grey", pattern)
    b = table_texture(SHAPE, (0.5, 0.5, 0.5), 7, "grey", pattern)
    assert a.shape == SHAPE + (3,) and a.dtype == np.float32 and 0.0 <= a.min() and a.max() <= 1.0
    assert np.array_equal(a, b)
    changed = np.abs(a - plain).max(axis=2) > 0.02
    assert 0.002 < changed.mean() < 0.98  # a pattern, not a new uniform colour
    other = table_texture(SHAPE, (0.5, 0.5, 0.5), 8, "grey", pattern)
    assert not np.array_equal(a, other)


def test_plain_keeps_the_kind_texture_and_an_unknown_pattern_is_refused():
    base = table_texture(SHAPE, (0.6, 0.5, 0.4), 3, "wood")
    assert np.array_equal(table_texture(SHAPE, (0.6, 0.5, 0.4), 3, "wood", "plain"), base)
    assert np.array_equal(apply_pattern(base, "plain", np.random.default_rng(0)), base)
    with pytest.raises(ValueError, match="unknown table pattern 'checker'"):
        table_texture(SHAPE, (0.6, 0.5, 0.4), 3, "wood", "checker")


def test_the_random_world_draws_every_pattern_and_colours_beyond_the_kinds_but_never_a_checker():
    draws = [draw_world(scene_rng(21, i), "mix") for i in range(200)]
    patterns = {d.table_pattern for d in draws}
    assert patterns == set(TABLE_PATTERNS)
    assert not any("checker" in p for p in TABLE_PATTERNS)
    assert not {d.table for d in draws} & set(OOD_TABLE_KINDS)
    hues = {int(np.argmax(d.table_rgb)) for d in draws}
    assert hues == {0, 1, 2}  # red-, green- and blue-dominant tables all occur
    d = draws[0].to_dict()
    assert WorldDraw.from_dict(d).table_pattern == d["table_pattern"]
    legacy = {k: v for k, v in d.items() if k != "table_pattern"}  # an fsg-sim-5 scene's draw
    assert WorldDraw.from_dict(legacy).table_pattern is None


def test_random_colours_span_dark_light_and_saturated():
    rng = np.random.default_rng(0)
    c = np.array([random_colour(rng) for _ in range(300)])
    assert c.min() >= 0 and c.max() <= 1
    assert c.max(axis=1).min() < 0.15 and c.max(axis=1).max() > 0.85
    assert (c.max(axis=1) - c.min(axis=1)).max() > 0.6
