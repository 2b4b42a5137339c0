"""fsg.sim scene dict -> GraspSample: crop offset, heights, categories (scene dict built by hand)."""

import numpy as np
import pytest
from fsg.geometry import GraspRectangle
from fsg.train.sim_samples import scene_to_sample


def test_scene_to_sample_crops_and_carries_labels():
    rgb = np.zeros((480, 640, 3), np.uint8)
    rgb[230:250, 300:340] = 200
    depth = np.full((480, 640), 1.0, np.float32)
    depth[230:250, 300:340] = 0.95
    depth[100:110, 200:210] = 0  # invalid -> inpainted
    r = GraspRectangle.from_grasp(320, 240, np.pi / 2, 30, 12)
    scene = {"rgb": rgb, "depth": depth, "rects": r.points[None].astype(np.float32),
             "grasp_heights": np.array([0.05], np.float32), "grasp_object": np.array([0], np.int32),
             "objects": [{"index": 0, "categories": ["transparent", "small"]}], "scene_index": 7, "split": "test",
             "intrinsics": np.array([609.7, 608.6, 319.5, 239.5]), "image_size": np.array([640, 480]),
             "T_world_camera": np.array([[1.0, 0, 0, 0], [0, -1, 0, 0], [0, 0, -1, 1], [0, 0, 0, 1]]),
             "table_plane": np.array([0, 0, -1.0, 1.0])}
    # the metric view (1.4 mm/px): the image centre at the view centre, the rectangle scaled by
    # (1 m / 1.4 mm) / fx
    m = scene_to_sample(scene)
    assert m.rects[0].center == pytest.approx((149.5 + 0.5 / 0.0014 / 609.7, 149.5 + 0.5 / 0.0014 / 608.6), abs=1e-6)
    assert m.rects[0].width == pytest.approx(30 / 0.0014 / 608.6, rel=1e-6)  # closing along y
    assert m.intrinsics.fx == pytest.approx(1 / 0.0014)
    s = scene_to_sample(scene, resolution_m=None)  # the plain centred crop of the old cards
    assert s.rgb.shape == (300, 300, 3) and s.depth.shape == (300, 300) and np.all(s.depth > 0)
    assert s.rects[0].center == (150.0, 150.0)
    assert np.allclose(s.heights_m, [0.05]) and s.categories == [("transparent", "small")]
    assert s.scene_id == "test7"
    assert s.rgb[150, 150, 0] == 200 and abs(s.depth[150, 150] - 0.95) < 0.01
    assert s.glass_mask is None  # the scene has no segmentation: nothing to mask


def _glass_scene(categories):
    """A 640 x 480 scene with one object (index 0) of `categories` at rows 220-260, cols 300-340."""
    seg = np.full((480, 640), -1, np.int32)
    seg[220:260, 300:340] = 0
    return {"rgb": np.zeros((480, 640, 3), np.uint8), "depth": np.full((480, 640), 1.0, np.float32), "seg": seg,
            "rects": np.zeros((0, 4, 2), np.float32), "grasp_heights": np.zeros(0, np.float32),
            "grasp_object": np.zeros(0, np.int32), "objects": [{"index": 0, "categories": categories}],
            "scene_index": 1, "split": "train", "intrinsics": np.array([609.7, 608.6, 319.5, 239.5]),
            "image_size": np.array([640, 480]),
            "T_world_camera": np.array([[1.0, 0, 0, 0], [0, -1, 0, 0], [0, 0, -1, 1], [0, 0, 0, 1]]),
            "table_plane": np.array([0, 0, -1.0, 1.0])}


def test_glass_mask_is_the_transparent_objects_pixels_in_the_view():
    s = scene_to_sample(_glass_scene(["transparent"]), resolution_m=None)  # plain crop at 170, 90
    assert s.glass_mask.shape == (300, 300) and s.glass_mask.dtype == bool
    assert s.glass_mask.sum() == 40 * 40 and s.glass_mask[130:170, 130:170].all()
    m = scene_to_sample(_glass_scene(["transparent"]))  # metric view: 1 m / 1.4 mm / fx ~ 1.17 px per px
    assert m.glass_mask[150, 150] and not m.glass_mask[0, 0]
    assert m.glass_mask.sum() == pytest.approx(40 * 40 * (1 / 0.0014 / 609.0) ** 2, rel=0.1)
    assert scene_to_sample(_glass_scene(["specular"])).glass_mask is None


def test_erase_glass_samples_erases_only_where_there_is_glass():
    """fsg eval --erase-glass's probe: the glass's depth becomes the table's, other samples stay."""
    from fsg.train.evaluate import erase_glass_samples

    glass = _glass_scene(["transparent"])
    glass["depth"][220:260, 300:340] = 0.95  # the glass seen 50 mm above the table
    g, plain = scene_to_sample(glass), scene_to_sample(_glass_scene(["specular"]))
    assert abs(g.depth[150, 150] - 0.95) < 0.01
    eg, ep = erase_glass_samples([g, plain])
    assert abs(eg.depth[150, 150] - 1.0) < 0.002 and np.allclose(eg.depth[~g.glass_mask][:100], 1.0, atol=1e-5)
    assert ep is plain and eg.rgb is g.rgb and eg.rects == g.rects  # only the depth changes


def test_fsg_eval_refuses_to_write_probe_figures_into_cards(capsys):
    from fsg.cli import main

    assert main(["eval", "--suite", "ood", "--erase-glass", "--write-cards", "--model", "models/fsg.onnx"]) == 2
    assert "--erase-glass is a probe" in capsys.readouterr().err
