"""The shipped FSG model through the service's pipeline on one scene seen from 0.7 m and 1.2 m:
the metric view makes the top grasp the same in the world (real PyBullet render, real onnxruntime)."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from .helpers import SHIPPED

pytest.importorskip("pybullet")


def _top_grasp(world, sess, card, height, shape_family, seed):
    from fsg.postprocess import decode_outputs, rank_grasps
    from fsg.preprocess import preprocess_view
    from fsg.sim.objects import object_library
    from fsg.sim.randomise import fixed_draw
    from fsg.view import card_resolution, network_view

    spec = next(o for o in object_library("test") if o.family == shape_family)
    world.reset()
    world.apply_draw(fixed_draw(np.random.default_rng(0), "fuzzy", height_m=height))
    world.spawn([spec], np.random.default_rng(seed))
    frame = world.capture(np.random.default_rng(seed))
    k, plane, T = frame.camera.intrinsics, frame.table_plane, frame.camera.T_world_camera
    view = network_view(k, plane, card["input"]["size"], card_resolution(card["input"]))
    pre = preprocess_view(frame.rgb, frame.depth, view, card["input"])
    names = [o.name for o in sess.get_outputs()]
    out = dict(zip(names, sess.run(None, {"input": pre.net_input[None]})))
    ranked = rank_grasps(decode_outputs(out, card["output"]), view, pre.depth_filled, plane, T, top_k=1,
                         postprocess=card.get("postprocess"))
    return ranked[0]


@pytest.mark.slow
@pytest.mark.parametrize("family,seed", [("battery", 3), ("card", 5)])
def test_same_top_grasp_in_the_world_from_0_7_and_1_2_m(family, seed):
    import onnxruntime as ort
    from fsg.geometry import angle_difference
    from fsg.sim.scene import SimWorld

    card = json.loads((SHIPPED / "fsg.json").read_text())
    assert card["input"].get("ground_resolution_m"), "the shipped FSG card states its ground resolution"
    sess = ort.InferenceSession(str(SHIPPED / "fsg.onnx"), providers=["CPUExecutionProvider"])
    with SimWorld(seed=0) as world:
        lo = _top_grasp(world, sess, card, 0.7, family, seed)
        hi = _top_grasp(world, sess, card, 1.2, family, seed)
    assert lo.world is not None and hi.world is not None
    d = math.hypot(lo.world.x - hi.world.x, lo.world.y - hi.world.y)
    assert d < 0.005, f"top grasps {d * 1000:.1f} mm apart"
    assert math.degrees(angle_difference(lo.world.yaw, hi.world.yaw)) < 10.0
    assert abs(lo.world.width - hi.world.width) < 0.01
    # the same pixel grasp would be 1.7x larger in the image from 0.7 m: the answer is in image pixels
    assert lo.grasp.width > hi.grasp.width * 1.3
