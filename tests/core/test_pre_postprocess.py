"""Shared pre-processing (filters, crop, inpaint, normalisation) and post-processing (maps -> grasps)."""

import math
import subprocess
import sys

import numpy as np
import pytest
from fsg.geometry import D435_640x480, TablePlane, angle_difference
from fsg.postprocess import AvoidZone, GraspMaps, decode_outputs, detect_grasps, rank_grasps
from fsg.preprocess import (
    PreprocessError,
    Roi,
    TemporalFilter,
    centred_roi,
    check_roi,
    content_roi,
    inpaint_depth,
    normalise_input,
    preprocess_frame,
    spatial_filter,
)
from fsg.view import crop_view


def test_spatial_filter_smooths_but_keeps_edges():
    rng = np.random.default_rng(0)
    d = np.full((60, 80), 1.0, np.float32)
    d[:, 40:] = 0.9  # a 10 cm step edge
    noisy = d + rng.normal(0, 0.002, d.shape).astype(np.float32)
    noisy[5, 5] = 0
    out = spatial_filter(noisy)
    assert out[5, 5] == 0  # holes stay holes
    assert np.std(out[10:, 5:35] - 1.0) < 0.7 * np.std(noisy[10:, 5:35] - 1.0)
    assert abs(out[:, 38].mean() - 1.0) < 0.003 and abs(out[:, 42].mean() - 0.9) < 0.003  # edge kept


def test_temporal_filter_persistence_and_blend():
    f = TemporalFilter(alpha=0.5, delta=0.02, persistence=2)
    a = np.full((4, 4), 1.0, np.float32)
    f(a)
    b = a.copy()
    b[0, 0] = 0  # drop-out
    b[1, 1] = 1.01
    out = f(b)
    assert out[0, 0] == pytest.approx(1.0)  # held from history
    assert out[1, 1] == pytest.approx(1.005)  # blended
    c = a.copy()
    c[2, 2] = 0.5  # a real change beyond delta is taken as is
    assert f(c)[2, 2] == pytest.approx(0.5)


def test_roi_checks():
    assert centred_roi(640, 480) == Roi(170, 90, 300)
    with pytest.raises(PreprocessError) as e:
        check_roi(Roi(400, 0), 640, 480)
    assert e.value.field == "roi"
    depth = np.full((480, 640), 1.0, np.float32)
    depth[50:90, 500:560] = 0.95
    roi = content_roi(depth, D435_640x480, TablePlane((0, 0, -1), 1.0))
    assert roi.x0 + roi.size == 640 or roi.x0 > 170  # moved towards the object on the right


def test_inpaint_fills_holes():
    d = np.full((50, 50), 0.8, np.float32)
    d[20:25, 20:25] = 0
    d[0, :] = np.nan
    out = inpaint_depth(d)
    assert np.all(np.isfinite(out)) and np.all(out > 0)
    assert np.allclose(out[20:25, 20:25], 0.8, atol=0.01)
    with pytest.raises(PreprocessError):
        inpaint_depth(np.zeros((10, 10), np.float32))


def test_normalise_channels():
    rng = np.random.default_rng(1)
    rgb = rng.integers(0, 255, (300, 300, 3), dtype=np.uint8)
    depth = np.full((300, 300), 1.0, np.float32)
    depth[100:150, 100:150] = 0.9
    x = normalise_input(rgb, depth)
    assert x.shape == (4, 300, 300) and x.dtype == np.float32
    assert abs(x[0].mean()) < 1e-5 and abs(x[1:].mean()) < 1e-5
    x1 = normalise_input(None, depth, {"channels": ["depth"]})
    assert x1.shape == (1, 300, 300)
    with pytest.raises(PreprocessError):
        normalise_input(None, depth)


def test_normalise_input_standardise_is_invariant_to_exposure_and_white_balance():
    """"standardise": each colour channel minus its crop mean, over one spread of the three, so a
    common gain and per-channel offsets (exposure, white balance, table colour) change nothing,
    while the channels keep their relative contrast; GG-CNN's global mean does not have that."""
    rng = np.random.default_rng(1)
    rgb = rng.integers(0, 100, (300, 300, 3)).astype(np.uint8)
    rgb[..., 2] //= 4  # blue has a quarter of the others' contrast
    brighter = (rgb.astype(np.int32) * 2 + np.array([40, 10, 25])).astype(np.uint8)  # exact, no clipping
    depth = np.full((300, 300), 1.0, np.float32)
    spec = {"channels": ["depth", "r", "g", "b"], "normalisation": {"rgb": "standardise"}}
    a, b = normalise_input(rgb, depth, spec), normalise_input(brighter, depth, spec)
    np.testing.assert_allclose(a, b, atol=1e-5)
    assert np.abs(a[1:].mean(axis=(1, 2))).max() < 1e-5 and abs(float(np.sqrt((a[1:] ** 2).mean())) - 1) < 1e-4
    assert a[3].std() < 0.5 * a[1].std()  # one spread for all three: relative contrast kept
    g1, g2 = normalise_input(rgb, depth), normalise_input(brighter, depth)
    assert np.abs(g1 - g2).max() > 0.1  # the GG-CNN normalisation follows the exposure
    flat = normalise_input(np.full((300, 300, 3), 128, np.uint8), depth, spec)
    assert np.isfinite(flat).all() and np.abs(flat[1:]).max() == 0  # a flat crop: zeros, no division by 0
    with pytest.raises(KeyError, match="normalisation.rgb"):
        normalise_input(rgb, depth, {"channels": ["depth", "r", "g", "b"], "normalisation": {"rgb": "zscore"}})


def test_preprocess_frame_pipeline():
    rgb = np.zeros((480, 640, 3), np.uint8)
    depth = np.full((480, 640), 1.0, np.float32)
    depth[200:220, 300:320] = 0  # hole in the crop
    p = preprocess_frame(rgb, depth)
    assert p.net_input.shape == (4, 300, 300) and p.roi == Roi(170, 90, 300)
    assert np.all(p.depth_filled > 0)
    with pytest.raises(PreprocessError) as e:
        preprocess_frame(rgb, np.zeros((480, 640), np.float32))
    assert e.value.field == "depth"


def _maps_with_peak(x, y, angle, width_px, height_m, s=300):
    vv, uu = np.mgrid[0:s, 0:s]
    q = np.exp(-((uu - x) ** 2 + (vv - y) ** 2) / (2 * 6.0 ** 2)).astype(np.float32)
    q += 0.6 * np.exp(-((uu - 60) ** 2 + (vv - 250) ** 2) / (2 * 4.0 ** 2))  # weaker second grasp
    ones = np.ones((1, 1, s, s), np.float32)
    return decode_outputs({"quality": q[None, None], "cos2": ones * math.cos(2 * angle),
                           "sin2": ones * math.sin(2 * angle), "width": ones * width_px / 150.0,
                           "height": ones * height_m / 0.2})


def test_detect_and_rank_grasps():
    maps = _maps_with_peak(120, 80, math.radians(35), 45.0, 0.05)
    found = detect_grasps(maps, top_k=3)
    assert len(found) == 2
    top = found[0].grasp
    assert (top.x, top.y) == (120, 80) and angle_difference(top.angle, math.radians(35)) < 1e-5
    assert top.width == pytest.approx(45.0, rel=1e-5) and found[0].h_pred == pytest.approx(0.05, rel=1e-5)
    assert found[1].grasp.quality < top.quality
    depth = np.full((300, 300), 1.0, np.float32)
    depth[75:85, 115:125] = 0.95
    T = np.eye(4)
    T[:3, :3] = np.diag([1.0, -1.0, -1.0])
    T[2, 3] = 1.0
    plane = TablePlane((0, 0, -1), 1.0)
    ranked = rank_grasps(maps, crop_view(D435_640x480, 170, 90, 300, plane), depth, plane, T, top_k=1)
    g = ranked[0]
    assert (g.grasp.x, g.grasp.y) == (290, 170)  # full-image coordinates
    assert g.h_meas == pytest.approx(0.05, abs=1e-4) and g.primitive.primitive == 2
    assert g.world is not None and g.world.z == pytest.approx(0.05, abs=1e-4)


def test_avoided_zone_drops_the_grasps_inside_it():
    maps = _maps_with_peak(120, 80, math.radians(35), 45.0, 0.05)
    # the strong grasp at (120, 80) avoided: the weaker one at (60, 250) is the top grasp, then
    # (weaker still) the peak's flank just outside the disc; nothing inside it
    zone = AvoidZone(np.array([[123.0, 78.0]]), 15.0)
    found = detect_grasps(maps, top_k=3, avoid=zone)
    assert (found[0].grasp.x, found[0].grasp.y) == (60, 250)
    assert all(not zone.mask((300, 300))[int(g.grasp.y), int(g.grasp.x)] for g in found)
    assert all(g.grasp.quality < 0.3 for g in found[1:])
    # a disc that only grazes the peak's flank (20 px away, radius 8) leaves it in place
    found = detect_grasps(maps, top_k=3, avoid=AvoidZone(np.array([[140.0, 80.0]]), 8.0))
    assert (found[0].grasp.x, found[0].grasp.y) == (120, 80)
    # both avoided: only the Eq. 5a arg-max outside the discs is left, never a point inside them
    zone = AvoidZone(np.array([[120.0, 80.0], [60.0, 250.0]]), 30.0)
    found = detect_grasps(maps, top_k=3, avoid=zone)
    assert len(found) == 1 and not zone.mask((300, 300))[int(found[0].grasp.y), int(found[0].grasp.x)]
    # a zone over the whole view: no grasp at all
    assert detect_grasps(maps, top_k=3, avoid=AvoidZone(np.array([[150.0, 150.0]]), 300.0)) == []
    # no centres: as without a zone
    assert [g.grasp.x for g in detect_grasps(maps, 3, avoid=AvoidZone(np.zeros((0, 2)), 20.0))] == [120, 60]


def test_plateau_of_maxima_gives_its_centre():
    q = np.zeros((100, 100), np.float32)
    q[40:43, 30:51] = 1.0  # a flat ridge of maxima: one grasp at its geometric centre
    z = np.zeros_like(q)
    maps = GraspMaps(q, z, z + 30, None, z + 1, z)
    found = detect_grasps(maps, top_k=5, postprocess={"gaussian_sigma_px": 0.0})
    assert len(found) == 1 and (found[0].grasp.x, found[0].grasp.y) == (40, 41)


def test_runtime_imports_without_torch_or_pybullet():
    code = (
        "import sys\n"
        "class Block:\n"
        "    def find_spec(self, name, path=None, target=None):\n"
        "        if name.split('.')[0] in ('torch', 'pybullet'): raise ImportError('blocked ' + name)\n"
        "sys.meta_path.insert(0, Block())\n"
        "import fsg.geometry, fsg.schemas, fsg.primitives, fsg.keys, fsg.frames, fsg.preprocess, fsg.postprocess\n"
        "print('ok')\n"
    )
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert r.returncode == 0, r.stderr
    assert r.stdout.strip() == "ok"


def _reference_pass(x, valid, alpha, delta):
    """Sequential form of one left -> right pass (the definition in fsg.preprocess)."""
    y = x.copy()
    for j in range(1, x.shape[1]):
        m = valid[:, j] & valid[:, j - 1] & (np.abs(x[:, j] - x[:, j - 1]) < delta)
        y[:, j] = np.where(m, alpha * x[:, j] + (1 - alpha) * y[:, j - 1], x[:, j])
    return y


def test_spatial_filter_matches_sequential_definition():
    rng = np.random.default_rng(4)
    d = (1.0 + rng.normal(0, 0.003, (40, 70))).astype(np.float32)
    d[:, 30:] -= 0.05
    d[rng.random(d.shape) < 0.1] = 0
    valid = d > 0
    from fsg.preprocess import _recursive_pass

    x = np.where(valid, d, 0).astype(np.float32)
    assert np.allclose(_recursive_pass(x, valid, 0.5, 0.02), _reference_pass(x, valid, 0.5, 0.02), atol=1e-6)
    y = x
    for t in (False, True):  # full filter = the four passes in order
        y = _reference_pass(y.T if t else y, valid.T if t else valid, 0.5, 0.02)
        y = _reference_pass(y[:, ::-1], (valid.T if t else valid)[:, ::-1], 0.5, 0.02)[:, ::-1]
        y = y.T if t else y
    ref = np.where(valid, y, 0)
    assert np.allclose(spatial_filter(d), ref, atol=1e-6)


def test_noisy_plateau_gives_its_centre_not_a_rim_peak():
    """A quality plateau over an object (as the networks predict) with a slightly higher bump near
    its rim: the grasp is the plateau's geometric centre (CCL of the maxima), not the bump."""
    rng = np.random.default_rng(0)
    vv, uu = np.mgrid[0:200, 0:200]
    disc = ((uu - 100) ** 2 + (vv - 90) ** 2) < 30 ** 2
    q = np.where(disc, 0.8, 0.0).astype(np.float32) + rng.normal(0, 0.02, (200, 200)).astype(np.float32)
    q[disc & (((uu - 125) ** 2 + (vv - 90) ** 2) < 4 ** 2)] = 0.9  # rim bump
    z = np.zeros_like(q)
    g = detect_grasps(GraspMaps(q, z, z + 30, None, z + 1, z), top_k=1)[0].grasp
    assert abs(g.x - 100) < 4 and abs(g.y - 90) < 4


def test_opening_limit_in_view_pixels_grows_with_the_top_height():
    from fsg.postprocess import opening_limit_px

    assert opening_limit_px(0.095, 0.0014, 1.0, 0.0) == pytest.approx(0.095 / 0.0014)
    assert opening_limit_px(0.095, 0.0014, 1.0, 0.1) == pytest.approx(0.095 / 0.0014 / 0.9)  # nearer the camera
    assert opening_limit_px(0.095, 0.0014, 1.0, -0.01) == opening_limit_px(0.095, 0.0014, 1.0, float("nan")) \
        == opening_limit_px(0.095, 0.0014, 1.0, 0.0)  # below the table or unknown: the table
    assert opening_limit_px(0.095, 0.0014, 0.6, 5.0) == pytest.approx(0.095 / 0.0014 * 2)  # top clipped at d / 2


def test_limit_openings_caps_only_wider_grasps_and_only_on_a_metric_view():
    from fsg.geometry import PixelGrasp
    from fsg.postprocess import CropGrasp, limit_openings

    wide, narrow = (CropGrasp(PixelGrasp(10, 20, 0.3, w, 0.9), 0.0) for w in (120.0, 40.0))
    capped, kept = limit_openings([wide, narrow], None, 0.0014, 1.0, [0.0, 0.0])
    assert capped.grasp.width == pytest.approx(0.095 / 0.0014)
    assert (capped.grasp.x, capped.grasp.y, capped.grasp.quality) == (10, 20, 0.9)
    assert capped.grasp.angle == pytest.approx(0.3)
    assert kept == narrow
    assert limit_openings([wide], None, None, 1.0, [0.0]) == [wide]  # a plain crop: no metric scale
    assert limit_openings([wide], {"max_opening_m": None}, 0.0014, 1.0, [0.0]) == [wide]  # the card turns it off
    (smaller,) = limit_openings([wide], {"max_opening_m": 0.05}, 0.0014, 1.0, [0.0])
    assert smaller.grasp.width == pytest.approx(0.05 / 0.0014)


def test_ranked_grasp_never_opens_wider_than_the_taught_opening_in_the_world():
    """A network answering a 140 px (196 mm on the table) opening over a 60 mm top: the answer's
    world width is the labels' widest opening, 95 mm, at that top; a 45 px one is unchanged."""
    from fsg.view import network_view

    plane = TablePlane((0, 0, -1), 1.0)
    view = network_view(D435_640x480, plane, 300, 0.0014)
    T = np.eye(4)
    T[:3, :3] = np.diag([1.0, -1.0, -1.0])
    T[2, 3] = 1.0
    for width_px, want_m in ((140.0, 0.095), (45.0, 45.0 * 0.0014 * 0.94)):
        maps = _maps_with_peak(150, 150, math.radians(20), width_px, 0.06)
        depth = np.full((300, 300), 1.0, np.float32)
        depth[140:161, 140:161] = 0.94
        (g,) = rank_grasps(maps, view, depth, plane, T, top_k=1)
        assert g.world.width == pytest.approx(want_m, rel=0.02)


def test_the_opening_limit_is_the_labels_widest_opening():
    from fsg.postprocess import DEFAULT_POSTPROCESS
    from fsg.sim.labels import LabelConfig

    assert DEFAULT_POSTPROCESS["max_opening_m"] == LabelConfig().max_open_m


def test_a_reading_behind_the_table_gives_the_pose_and_opening_at_the_table():
    """A mirror image 0.4 m under a 1.0 m table at a grasp 100 px off the view's centre: the grasp's
    world pose and opening are the table's (the same as for a reading on the table), while h_m and
    I_d keep the reading."""
    from fsg.view import network_view

    plane = TablePlane((0, 0, -1), 1.0)
    view = network_view(D435_640x480, plane, 300, 0.0014)
    T = np.eye(4)
    T[:3, :3] = np.diag([1.0, -1.0, -1.0])
    T[2, 3] = 1.0
    maps = _maps_with_peak(250, 150, math.radians(20), 40.0, 0.0)
    worlds = {}
    for name, z in (("table", 1.0), ("behind", 1.4)):
        depth = np.full((300, 300), 1.0, np.float32)
        depth[140:161, 240:261] = z
        (g,) = rank_grasps(maps, view, depth, plane, T, top_k=1)
        worlds[name] = g
    table, behind = worlds["table"], worlds["behind"]
    assert behind.depth_m == pytest.approx(1.4) and behind.h_meas == pytest.approx(-0.4, abs=1e-3)
    assert behind.world.width == pytest.approx(table.world.width) == pytest.approx(40 * 0.0014, rel=1e-3)
    assert (behind.world.x, behind.world.y) == pytest.approx((table.world.x, table.world.y), abs=1e-9)
    assert behind.world.z == pytest.approx(0.0, abs=1e-6)
    assert (behind.grasp.x, behind.grasp.y) == pytest.approx((table.grasp.x, table.grasp.y), abs=1e-9)
