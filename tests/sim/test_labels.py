"""Geometric grasp labels: inside the image, on the object, within the hand, true heights."""

import math

import cv2
import numpy as np
from fsg.geometry import GraspRectangle, width_px_to_m
from fsg.sim.labels import LabelConfig, label_to_world, scene_grasps

from .helpers import place, spec_of


def test_labels_cover_the_object_with_valid_rectangles(world):
    cfg = LabelConfig()
    for fam in ("glass", "box", "spoon", "coin", "card", "bowl"):
        b, fr = place(world, spec_of(fam), xy=(0.02, -0.03), yaw=0.7)
        lab = scene_grasps(fr, cfg)
        assert len(lab) >= 20, fam  # tens of labels per object
        assert (lab.body_ids == b).all()
        r = lab.rects
        assert (r[..., 0] >= 0).all() and (r[..., 0] <= 639).all() and (r[..., 1] >= 0).all() and (r[..., 1] <= 479).all()
        m = fr.seg == b
        obj_h = fr.objects[0].max_height_m
        angles = set()
        for i in range(len(lab)):
            g = lab.grasp(i)
            assert -math.pi / 2 < g.angle <= math.pi / 2 + 1e-6
            # rectangle corners == the geometry module's rectangle of that grasp
            assert np.allclose(GraspRectangle.from_grasp(g.x, g.y, g.angle, g.width, g.length).points, r[i], atol=1e-3)
            # the centre lies on (or within 2 px of) the object
            x, y = int(round(g.x)), int(round(g.y))
            assert m[max(0, y - 2):y + 3, max(0, x - 2):x + 3].any(), fam
            # opening within the hand, at the object's depth
            assert width_px_to_m(g.width, 1.0 - obj_h, 609.15) <= cfg.max_open_m + 1e-6
            assert 0 < lab.heights_m[i] <= obj_h + 1e-4
            angles.add(round(float(g.angle), 3))
        assert len(angles) >= 3, fam
        # the height of a label is the object's true top between the fingers
        height = np.where(m, 1.0 - fr.depth_ideal, 0.0)
        for i in range(0, len(lab), 5):
            poly = np.zeros(m.shape, np.uint8)
            cv2.fillConvexPoly(poly, np.round(r[i]).astype(np.int32), 1)
            top = float(height[poly.astype(bool)].max())
            assert abs(top - float(lab.heights_m[i])) < 0.0015 + 0.1 * top, (fam, top, lab.heights_m[i])


def test_round_objects_get_all_angles_and_long_ones_across(world):
    _, fr = place(world, spec_of("glass"))
    lab = scene_grasps(fr, LabelConfig(max_per_object=10_000))
    assert len({round(float(a), 3) for a in lab.angles}) == LabelConfig().n_angles
    _, fr = place(world, spec_of("spoon"), yaw=0.0)
    lab = scene_grasps(fr, LabelConfig(max_per_object=10_000))
    # the spoon lies along world x = image x: closing lines mostly across it (near +-90 deg)
    assert np.median(np.abs(lab.angles)) > math.radians(45)


def test_world_labels_land_on_the_object(world):
    import pybullet as pb

    b, fr = place(world, spec_of("box"), xy=(-0.05, 0.06))
    lab = scene_grasps(fr)
    lo, hi = pb.getAABB(b, physicsClientId=world.client)
    for i in range(0, len(lab), 7):
        wg = label_to_world(lab.grasp(i), float(lab.heights_m[i]), fr.camera)
        assert lo[0] - 0.005 <= wg.x <= hi[0] + 0.005 and lo[1] - 0.005 <= wg.y <= hi[1] + 0.005
        assert abs(wg.z - lab.heights_m[i]) < 1e-6
        assert wg.width <= LabelConfig().max_open_m + 1e-3


def test_clutter_labels_keep_clear_of_other_objects(world):
    rng = np.random.default_rng(3)
    world.reset()
    from fsg.sim.objects import object_library, sample_objects

    world.spawn(sample_objects(object_library("train"), rng, 4), rng)
    fr = world.capture(rng)
    lab = scene_grasps(fr)
    assert len(lab) > 0
    height = 1.0 - fr.depth_ideal
    assert len(set(lab.body_ids.tolist())) >= 2
    for i in range(len(lab)):
        other = (fr.seg >= 0) & (fr.seg != lab.body_ids[i]) & (height > 0.004)
        poly = np.zeros(other.shape, np.uint8)
        cv2.fillConvexPoly(poly, np.round(lab.rects[i]).astype(np.int32), 1)
        # no other (standing) object inside the rectangle, up to the rasterised border
        inner = cv2.erode(poly, np.ones((3, 3), np.uint8)).astype(bool)
        assert not (other & inner).any()
