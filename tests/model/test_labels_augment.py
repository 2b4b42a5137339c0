"""Label painting and augmentation alignment."""

import math

import numpy as np
import pytest
from fsg.geometry import GraspRectangle, angle_difference
from fsg.train.augment import apply_transform, augment, similarity_matrix
from fsg.train.labels import compact_polygon, paint_labels


def recover(maps):
    """Centre, angle and width of the single painted region (mean over the quality mask)."""
    m = maps["quality"] > 0.5
    ys, xs = np.nonzero(m)
    ang = 0.5 * math.atan2(maps["sin2"][m].mean(), maps["cos2"][m].mean())
    return xs.mean(), ys.mean(), ang, maps["width"][m].mean() * 150.0, m.sum()


def test_paint_single_rectangle_values_and_region():
    r = GraspRectangle.from_grasp(150, 120, math.radians(30), 60, 30)
    maps = paint_labels([r], heights_m=[0.05])
    x, y, ang, w, area = recover(maps)
    assert abs(x - 150) < 1 and abs(y - 120) < 1
    assert angle_difference(ang, math.radians(30)) < 1e-4
    assert abs(w - 60) < 1e-3
    assert abs(area - 60 / 3 * 30) < 0.1 * 600  # the centre third of the opening
    np.testing.assert_allclose(maps["height"][maps["quality"] > 0], 0.05 / 0.2, rtol=1e-6)
    # nothing painted outside the compact polygon
    outside = maps["quality"] == 0
    for k in ("cos2", "sin2", "width", "height"):
        assert not maps[k][outside].any()


def test_width_and_height_clipped_and_height_map():
    r = GraspRectangle.from_grasp(100, 100, 0.0, 400, 20)  # wider than the 150 px scale
    hm = np.full((300, 300), 0.5, np.float32)  # taller than the 0.2 m scale
    maps = paint_labels([r], height_map_m=hm)
    q = maps["quality"] > 0
    assert maps["width"][q].max() == 1.0 and maps["height"][q].max() == 1.0
    with pytest.raises(ValueError, match="heights_m"):
        paint_labels([r], heights_m=[0.1, 0.2])


def test_compact_polygon_is_centre_third():
    r = GraspRectangle.from_grasp(0, 0, 0.0, 90, 10)
    p = compact_polygon(r)
    assert np.isclose(np.ptp(p[:, 0]), 30) and np.isclose(np.ptp(p[:, 1]), 10)


@pytest.mark.parametrize("rot_deg", [0.0, 35.0, 90.0, -120.0])
def test_rotation_keeps_labels_aligned_with_image(rot_deg):
    """Draw a bar, put a grasp across it, rotate everything, recover the grasp from the maps."""
    size = (300, 300)
    rgb = np.zeros((300, 300, 3), np.uint8)
    depth = np.full((300, 300), 1.0, np.float32)
    # a bar along image x at (150, 130), 80 long, 24 thick; the grasp closes across it (theta = 90 deg)
    rgb[118:142, 110:190] = 255
    depth[118:142, 110:190] = 0.95
    rect = GraspRectangle.from_grasp(150, 130, math.pi / 2, 40, 20)
    M = similarity_matrix(size, math.radians(rot_deg), 1.1, (7.0, -5.0))
    rgb_t, depth_t, rects_t, _ = apply_transform(M, rgb, depth, [rect])
    maps = paint_labels(rects_t)
    x, y, ang, w, _ = recover(maps)
    # expected centre = M applied to (150, 130); expected angle rotated CCW by rot
    cx, cy = M @ np.array([150, 130, 1.0])
    assert abs(x - cx) < 1.0 and abs(y - cy) < 1.0
    assert angle_difference(ang, math.pi / 2 + math.radians(rot_deg)) < math.radians(1)
    assert abs(w - 44) < 0.5  # zoom 1.1
    # the image moved with the labels: the grasp centre lies on the bar, and the closing line
    # crosses the bar (bright at the centre, dark 30 px away along the closing direction)
    assert rgb_t[int(round(y)), int(round(x))].min() > 200 and depth_t[int(round(y)), int(round(x))] < 0.96
    u = np.array([math.cos(ang), -math.sin(ang)])
    px, py = np.round(np.array([x, y]) + 30 * u).astype(int)
    assert rgb_t[py, px].max() < 50
    # along the jaw direction (the bar axis) it stays bright
    v = np.array([math.sin(ang), math.cos(ang)])
    px, py = np.round(np.array([x, y]) + 25 * v).astype(int)
    assert rgb_t[py, px].min() > 200


def test_random_augment_is_seeded_and_moves_extra_maps():
    rgb = np.random.default_rng(0).integers(0, 255, (300, 300, 3), dtype=np.uint8)
    depth = np.ones((300, 300), np.float32)
    hm = np.zeros((300, 300), np.float32)
    hm[140:160, 140:160] = 0.05
    r = GraspRectangle.from_grasp(150, 150, 0.3, 30, 15)
    a = augment(np.random.default_rng(5), rgb, depth, [r], [hm])
    b = augment(np.random.default_rng(5), rgb, depth, [r], [hm])
    assert np.array_equal(a[0], b[0]) and np.allclose(a[2][0].points, b[2][0].points)
    cx, cy = a[2][0].center
    assert a[3][0][int(round(cy)), int(round(cx))] == pytest.approx(0.05)


def test_photometric_changes_colour_and_depth_within_bounds_and_is_seeded():
    from fsg.train.augment import AugmentConfig, photometric

    rgb = np.full((300, 300, 3), (200, 60, 30), np.uint8)  # a red-brown table
    depth = np.full((300, 300), 1.0, np.float32)
    cfg = AugmentConfig(channel_shuffle_p=1.0, grey_p=0.0)
    outs = [photometric(np.random.default_rng(s), rgb, depth, cfg) for s in range(12)]
    a, b = photometric(np.random.default_rng(3), rgb, depth, cfg), outs[3]
    assert np.array_equal(a[0], b[0]) and np.array_equal(a[1], b[1])
    # the dominant channel moves: a red table is seen as green- or blue-dominant too
    dominant = {int(np.argmax(o[0].reshape(-1, 3).mean(0))) for o in outs}
    assert len(dominant) >= 2
    for r, d in outs:
        assert r.dtype == np.uint8 and d.dtype == np.float32 and r.shape == rgb.shape
        # depth: ramp <= tan(0.75 deg) * 1.4 mm/px * 212 px (corner) ~ 3.9 mm, noise <= 1 mm sigma
        assert abs(float(np.median(d)) - 1.0) < 1e-3
        assert float(np.abs(d - 1.0).max()) < 0.004 + 6 * cfg.depth_noise_m
    off = AugmentConfig(photometric=False)
    _, d0, _, _ = augment(np.random.default_rng(1), rgb, depth, [], [], off)
    assert np.allclose(d0, 1.0)


def test_photometric_leaves_a_missing_rgb_missing():
    from fsg.train.augment import photometric

    r, d = photometric(np.random.default_rng(0), None, np.ones((40, 40), np.float32))
    assert r is None and d.shape == (40, 40)


def test_erase_glass_replaces_the_glass_by_the_table_around_it():
    from fsg.train.augment import GLASS_ERASE_GROW_PX, erase_glass

    yy, xx = np.mgrid[0:120, 0:120]
    table = (1.0 + 0.00005 * xx).astype(np.float32)  # a table 2 deg off the view plane (1.4 mm/px)
    depth = table.copy()
    mask = np.zeros((120, 120), bool)
    mask[40:70, 50:80] = True
    depth[mask] = 0.93  # a glass 70 mm tall, its rim bleeding one pixel
    depth[39, 50:80] = 0.96
    out = erase_glass(depth, mask)
    assert out.dtype == np.float32 and np.all(out > 0)
    assert np.abs(out - table)[35:75, 45:85].max() < 0.001  # the table's slope carries across
    far = np.ones_like(mask)
    far[40 - GLASS_ERASE_GROW_PX:70 + GLASS_ERASE_GROW_PX, 50 - GLASS_ERASE_GROW_PX:80 + GLASS_ERASE_GROW_PX] = False
    assert np.array_equal(out[far], depth[far])  # only the grown mask changes
    assert np.array_equal(erase_glass(depth, np.zeros_like(mask)), depth)
    assert np.array_equal(erase_glass(depth, np.ones_like(mask)), depth)  # no table left to fill from


def test_seen_through_glass_keeps_the_sensors_depth_texture_where_a_hole_is_smooth():
    """see_through_rng: the erased patch is the inpainted table plus the sensor's own texture from
    elsewhere in the image (same spread, no edge carried over), not a filled hole's smooth surface."""
    import cv2
    from fsg.train.augment import erase_glass, see_through_texture

    rng = np.random.default_rng(3)
    noise = cv2.GaussianBlur(rng.normal(0, 0.002, (160, 160)).astype(np.float32), (0, 0), 1.0)
    depth = 1.0 + noise
    mask = np.zeros((160, 160), bool)
    mask[60:100, 60:100] = True
    depth[mask] = 0.95  # an object 50 mm tall: its edge must not be copied as texture
    hole = erase_glass(depth, mask, grow_px=0)
    seen = erase_glass(depth, mask, grow_px=0, see_through_rng=np.random.default_rng(0))

    def texture(d):
        return (d - cv2.GaussianBlur(d, (0, 0), 3.0))[65:95, 65:95].std()

    table = (depth - cv2.GaussianBlur(depth, (0, 0), 3.0))[10:40, 10:40].std()
    assert texture(hole) < 0.3 * table  # a hole's inpainting is smooth
    assert 0.7 * table < texture(seen) < 1.3 * table  # seen through: the table's own texture
    assert abs(float((seen - hole)[mask].mean())) < 0.0005  # the same surface on average
    assert np.abs(seen - 1.0)[mask].max() < 0.02  # no 50 mm edge carried into the patch
    assert np.array_equal(seen[~mask], hole[~mask])  # outside the patch nothing changes
    tex = see_through_texture(depth, mask)
    assert np.all(tex[mask] == 0) and np.abs(tex).max() < 0.02


def test_make_example_sees_through_with_its_probability_and_else_draws_as_before():
    from fsg.train.config import TrainConfig
    from fsg.train.trainer import input_spec, make_example, train

    from .toydata import toy_samples

    s = toy_samples(1)[0]
    s.glass_mask = np.asarray(s.depth < 0.999)
    s.depth = s.depth + np.random.default_rng(1).normal(0, 0.001, s.depth.shape).astype(np.float32)  # sensor noise
    spec, heads = input_spec("ggcnn2-depth"), ("quality",)
    base = dict(photometric=False, glass_erase_p=1.0)
    x0, _, _ = make_example(s, spec, heads, np.random.default_rng(0), TrainConfig(**base))
    x1, _, _ = make_example(s, spec, heads, np.random.default_rng(0), TrainConfig(**base, glass_erase_see_through=0.0))
    assert np.array_equal(x0, x1)  # off (the default): the random stream and the example are unchanged
    x2, _, _ = make_example(s, spec, heads, np.random.default_rng(0), TrainConfig(**base, glass_erase_see_through=1.0))
    assert not np.array_equal(x0, x2)
    with pytest.raises(ValueError, match="glass_erase_see_through"):
        train(toy_samples(2), TrainConfig(glass_erase_see_through=2.0), "unused")


def _paint_one_by_one(rects, shape, heights_m=None, height_map_m=None, width_scale_px=150.0, height_scale_m=0.2):
    """The painter as it was before its owner map: one full-image mask per rectangle, painted over
    the earlier ones (the reference the fast painter must equal bit for bit)."""
    import cv2

    def compact(r):  # the centre third, one rectangle at a time
        p = r.points
        c = p.mean(axis=0)
        u = (p[1] - p[0]) / 2.0 * (1.0 / 3.0)
        v = (p[2] - p[1]) / 2.0
        return np.stack([c - u - v, c + u - v, c + u + v, c - u + v])

    maps = {k: np.zeros(shape, np.float32) for k in ("quality", "cos2", "sin2", "width", "height")}
    for i, r in enumerate(rects):
        mask = np.zeros(shape, np.uint8)
        pts = np.round(compact(r) * 16.0).astype(np.int32).reshape(-1, 1, 2)
        cv2.fillPoly(mask, [pts], 1, lineType=cv2.LINE_8, shift=4)
        mask = mask.astype(bool)
        if not mask.any():
            continue
        theta = r.angle
        maps["quality"][mask] = 1.0
        maps["cos2"][mask] = math.cos(2 * theta)
        maps["sin2"][mask] = math.sin(2 * theta)
        maps["width"][mask] = min(max(r.width / width_scale_px, 0.0), 1.0)
        if heights_m is not None:
            maps["height"][mask] = min(max(float(heights_m[i]) / height_scale_m, 0.0), 1.0)
        elif height_map_m is not None:
            maps["height"][mask] = np.clip(np.asarray(height_map_m, np.float32)[mask] / height_scale_m, 0, 1)
    return maps


@pytest.mark.parametrize("seed", range(4))
def test_owner_map_painter_equals_painting_one_by_one(seed):
    """Hundreds of overlapping rectangles, some across the border and some wholly outside, with
    heights per rectangle, a height map or none: the same maps bit for bit as the reference."""
    rng = np.random.default_rng(seed)
    shape = (300, 300) if seed % 2 == 0 else (160, 200)
    rects = [GraspRectangle.from_grasp(float(rng.uniform(-40, shape[1] + 40)), float(rng.uniform(-40, shape[0] + 40)),
                                       float(rng.uniform(-math.pi, math.pi)), float(rng.uniform(2, 220)),
                                       float(rng.uniform(2, 60))) for _ in range(250)]
    heights = [float(v) for v in rng.uniform(-0.02, 0.3, len(rects))]
    hmap = rng.uniform(-0.01, 0.25, shape).astype(np.float32)
    for kw in ({"heights_m": heights}, {"height_map_m": hmap}, {}):
        got, want = paint_labels(rects, shape, **kw), _paint_one_by_one(rects, shape, **kw)
        for k in want:
            assert got[k].dtype == np.float32 and np.array_equal(got[k], want[k]), (k, kw.keys())
    assert paint_labels(rects, shape)["quality"].any()
    assert not paint_labels([GraspRectangle.from_grasp(-100, -100, 0.0, 20, 10)], shape)["quality"].any()
    assert not paint_labels([], shape)["quality"].any()
