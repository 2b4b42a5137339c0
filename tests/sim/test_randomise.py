"""The randomised world (fsg.sim.randomise) and the metric view on rendered scenes."""

import numpy as np
import pytest
from fsg.sim.dataset_reader import scene_camera, scene_table_plane
from fsg.sim.dataset_scene import generate_scene, scene_rng
from fsg.sim.objects import object_library
from fsg.sim.randomise import CAMERA_PRESETS, OOD_TABLE_KINDS, TABLE_KINDS, WorldDraw, draw_world, fixed_draw
from fsg.sim.scene import SimWorld
from fsg.view import DEFAULT_GROUND_RESOLUTION_M, network_view


def test_draws_are_reproducible_from_the_seed_and_cover_the_ranges():
    a = [draw_world(scene_rng(5, i), "mix").to_dict() for i in range(40)]
    b = [draw_world(scene_rng(5, i), "mix").to_dict() for i in range(40)]
    assert a == b
    assert draw_world(scene_rng(6, 0), "mix").to_dict() != a[0]
    assert WorldDraw.from_dict(a[3]).to_dict() == a[3]  # what the dataset stores reads back
    heights = [d["height_m"] for d in a]
    assert 0.55 <= min(heights) and max(heights) <= 1.25 and max(heights) - min(heights) > 0.4
    assert max(d["tilt_deg"] for d in a) <= 15.0 and sum(d["tilt_deg"] > 0 for d in a) >= 10
    assert {d["sensor"] for d in a} == {"fuzzy", "stereo"}
    assert {d["camera"] for d in a} <= {p[0] for p in CAMERA_PRESETS} and len({d["camera"] for d in a}) >= 3
    assert {d["table"] for d in a} <= set(TABLE_KINDS) and not {d["table"] for d in a} & set(OOD_TABLE_KINDS)
    stereo = [d for d in a if d["sensor"] == "stereo"]
    assert all(d["sensor_params"]["baseline_m"] > 0 and d["sensor_params"]["num_disparities"] % 16 == 0
               for d in stereo)


@pytest.fixture(scope="module")
def world():
    w = SimWorld(seed=0)
    yield w
    w.close()


def test_a_random_scene_is_reproducible_and_records_its_draw(world):
    lib = object_library("train")
    s1 = generate_scene(world, lib, 9, 3, clutter=6, world_kind="random", sensor="mix")
    s2 = generate_scene(world, lib, 9, 3, clutter=6, world_kind="random", sensor="mix")
    assert s1["draw"] == s2["draw"] and s1["draw"]["camera"]
    for key in ("rgb", "depth", "depth_ideal", "rects", "T_world_camera", "table_plane"):
        assert np.array_equal(s1[key], s2[key]), key
    w, h = s1["image_size"]
    assert s1["rgb"].shape == (h, w, 3)
    assert s1["intrinsics"][0] == pytest.approx(s1["draw"]["intrinsics"][0])


def _view_of_object(world, height):
    lib = object_library("test")
    box = next(o for o in lib if o.family == "box")
    rng = np.random.default_rng(3)
    world.reset()
    world.apply_draw(fixed_draw(rng, "ideal", height_m=height))
    world.spawn([box], np.random.default_rng(4))  # same drop: same pose at both heights
    frame = world.capture(np.random.default_rng(1))
    k = frame.camera.intrinsics
    view = network_view(k, frame.table_plane, 300, DEFAULT_GROUND_RESOLUTION_M)
    hmap = view.table_height_map(frame.table_plane, view.warp_depth(frame.depth_ideal))
    mask = hmap > 0.01
    ys, xs = np.nonzero(mask)
    centre = view.view_camera(frame.camera.T_world_camera).pixel_to_world(
        xs.mean(), ys.mean(), view.camera_height_m - float(np.median(hmap[mask])))
    return mask.sum(), centre, float(np.percentile(hmap[mask], 95))


def test_the_object_looks_the_same_in_the_view_from_0_7_and_1_2_m(world):
    area_lo, c_lo, h_lo = _view_of_object(world, 0.7)
    area_hi, c_hi, h_hi = _view_of_object(world, 1.2)
    world.apply_draw(None)
    assert area_hi == pytest.approx(area_lo, rel=0.12)  # metric scale: same size in view pixels
    assert np.linalg.norm(c_hi[:2] - c_lo[:2]) < 0.004  # same place in the world (m)
    assert h_hi == pytest.approx(h_lo, abs=0.003)  # same height above the table (m)


def test_the_recorded_geometry_rebuilds_the_camera(world):
    lib = object_library("train")
    s = generate_scene(world, lib, 2, 0, world_kind="random", sensor="fuzzy")
    cam = scene_camera(s)
    plane = scene_table_plane(s)
    assert cam.intrinsics.width == s["image_size"][0]
    # the recorded plane (with the draw's fit error) is within a few mm of the camera height
    assert plane.d == pytest.approx(s["draw"]["height_m"], abs=0.0031)  # the camera height +- the fit error
    world.apply_draw(None)


def test_generate_refuses_inconsistent_world_options(tmp_path):
    from fsg.sim.dataset import generate
    from fsg.sim.dataset_files import DatasetError

    with pytest.raises(DatasetError, match="--world random"):
        generate(tmp_path / "a", 1, sensor="mix")  # the mix is drawn per scene of the random world
    with pytest.raises(DatasetError, match="split must be"):
        generate(tmp_path / "b", 1, split="validation")
    with pytest.raises(DatasetError, match="world must be"):
        generate(tmp_path / "c", 1, world="moon")
    generate(tmp_path / "d", 1, split="holdout", overrides={"height_m": 0.8}, progress=False)
    with pytest.raises(DatasetError, match="overrides"):  # the same directory, another configuration
        generate(tmp_path / "d", 1, split="holdout", overrides={"height_m": 0.9}, progress=False)


def test_fixed_draw_changes_one_thing():
    d = fixed_draw(np.random.default_rng(0), "fuzzy", height_m=0.6)
    ref = fixed_draw(np.random.default_rng(0), "fuzzy")
    diff = {k for k, v in d.to_dict().items() if v != ref.to_dict()[k]}
    assert diff == {"height_m"}
    with pytest.raises(ValueError, match="table must be one of"):
        fixed_draw(np.random.default_rng(0), table="purple")
