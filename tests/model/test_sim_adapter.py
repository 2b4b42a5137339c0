"""fsg.sim scene dict -> GraspSample: crop offset, heights, categories (scene dict built by hand)."""

import numpy as np
from fsg.geometry import GraspRectangle
from fsg.train.sim_adapter import scene_to_sample


def test_scene_to_sample_crops_and_carries_labels():
    rgb = np.zeros((480, 640, 3), np.uint8)
    rgb[230:250, 300:340] = 200
    depth = np.full((480, 640), 1.0, np.float32)
    depth[230:250, 300:340] = 0.95
    depth[100:110, 200:210] = 0  # invalid -> inpainted
    r = GraspRectangle.from_grasp(320, 240, np.pi / 2, 30, 12)
    scene = {"rgb": rgb, "depth": depth, "rects": r.points[None].astype(np.float32),
             "grasp_heights": np.array([0.05], np.float32), "grasp_object": np.array([0], np.int32),
             "objects": [{"index": 0, "categories": ["transparent", "small"]}], "scene_index": 7, "split": "test"}
    s = scene_to_sample(scene)
    assert s.rgb.shape == (300, 300, 3) and s.depth.shape == (300, 300) and np.all(s.depth > 0)
    assert s.rects[0].center == (150.0, 150.0)
    assert np.allclose(s.heights_m, [0.05]) and s.categories == [("transparent", "small")]
    assert s.scene_id == "test7"
    assert s.rgb[150, 150, 0] == 200 and abs(s.depth[150, 150] - 0.95) < 0.01
