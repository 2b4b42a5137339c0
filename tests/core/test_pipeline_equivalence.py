"""Issue 14's faster pre- and post-processing gives the old answers bit for bit: fsg.preprocess
(which also feeds training), fsg.view and fsg.postprocess against the frozen old code
(reference_pipeline.py) on real rendered RGB-D frames (PyBullet, the fuzzy sensor: dropouts,
flying pixels, edges) from a straight, a tilted and a random-world camera, on the shipped FSG
network's real maps (onnxruntime, CPU provider), and on edge cases (NaN / inf / negative depth,
views at the image border, plain crops, filter margins below the warp's window)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import reference_pipeline as ref
import reference_session17 as ref17
from fsg.geometry import CameraIntrinsics, TablePlane, fit_table_plane
from fsg.postprocess import GraspMaps, decode_outputs, detect_grasps, rank_grasps
from fsg.preprocess import (
    FilterConfig,
    PreprocessError,
    TemporalFilter,
    inpaint_depth,
    normalise_input,
    preprocess_view,
    spatial_filter,
    view_depth,
    view_depth_filled,
)
from fsg.view import ViewError, network_view

SHIPPED = Path(__file__).resolve().parents[2] / "models"
RES = 0.0014


def same(a, b) -> bool:
    """The same dtype, shape and bytes (NaN payloads and signed zeros included)."""
    a, b = np.asarray(a), np.asarray(b)
    return a.dtype == b.dtype and a.shape == b.shape and a.tobytes() == b.tobytes()


@pytest.fixture(scope="module")
def frames():
    """Three rendered frames: straight down at 1.0 m, 25 deg tilt at 0.7 m, a random world
    (848 x 480 camera, its own intrinsics); each with its camera, true table plane and the plane
    the service would fit."""
    pytest.importorskip("pybullet")
    from fsg.sim.objects import object_library
    from fsg.sim.randomise import draw_world, fixed_draw
    from fsg.sim.scene import SimWorld

    specs = object_library("test")
    out = []
    with SimWorld(seed=0) as w:
        for i, draw in enumerate((fixed_draw(np.random.default_rng(0), "fuzzy", height_m=1.0),
                                  fixed_draw(np.random.default_rng(0), "fuzzy", height_m=0.7, tilt_deg=25.0),
                                  draw_world(np.random.default_rng(5)))):
            w.reset()
            w.apply_draw(draw)
            w.spawn(specs[4 * i:4 * i + 4], np.random.default_rng(i + 1))
            f = w.capture(np.random.default_rng(i + 2))
            k = f.camera.intrinsics
            fitted = fit_table_plane(f.depth, k, max_points=2000, iterations=60)
            out.append({"rgb": f.rgb, "depth": f.depth, "k": k, "plane": f.table_plane, "fitted": fitted,
                        "T": f.camera.T_world_camera})
    return out


def _views(fr):
    """Views the service builds for this frame: metric (centred, at two corners of the image, two
    resolutions, fitted and true plane) and plain crops; those that do not fit are skipped."""
    k = fr["k"]
    cases = [dict(resolution_m=RES), dict(resolution_m=RES, roi_xy=(0, 0)),
             dict(resolution_m=RES, roi_xy=(k.width - 300, k.height - 300)), dict(resolution_m=0.0011),
             dict(resolution_m=None), dict(resolution_m=None, roi_xy=(k.width - 300, 0))]
    views = []
    for plane in (fr["fitted"], fr["plane"]):
        for kw in cases:
            try:
                views.append(network_view(k, plane, 300, **kw))
            except ViewError:
                pass
    assert len(views) >= 6
    return views


# ----------------------------------------------------------------------------- pre-processing

def test_spatial_filter_is_the_old_one_bit_for_bit(frames):
    rng = np.random.default_rng(0)
    for fr in frames:
        d = fr["depth"]
        for x0, y0, x1, y1 in ((0, 0, d.shape[1], d.shape[0]), (150, 80, 470, 400), (3, 5, 6, 300), (10, 10, 11, 12)):
            assert same(spatial_filter(d[y0:y1, x0:x1]), ref.spatial_filter(d[y0:y1, x0:x1]))
        assert same(spatial_filter(d, 0.3, 0.05, 2), ref.spatial_filter(d, 0.3, 0.05, 2))
    for shape in ((1, 1), (1, 7), (2, 17), (33, 2), (16, 16), (17, 31)):  # spans shorter than the doubling
        x = (1 + rng.normal(0, 0.01, shape)).astype(np.float32)
        x[rng.random(shape) < 0.2] = 0
        assert same(spatial_filter(x, 1.0, 0.02), ref.spatial_filter(x, 1.0, 0.02))
        assert same(spatial_filter(x), ref.spatial_filter(x))


def test_view_depth_and_the_windowed_path_are_the_old_one_bit_for_bit(frames):
    for fr in frames:
        for view in _views(fr):
            f_old, filled_old = ref.view_depth(fr["depth"], view)
            f_new, filled_new = view_depth(fr["depth"], view)
            assert same(f_new, f_old) and same(filled_new, filled_old)
            assert same(view_depth_filled(fr["depth"], view), filled_old)
            assert same(view.depth_factor(), ref.depth_factor(view))
            assert same(view.warp_depth(fr["depth"]), ref.warp_depth(view, fr["depth"]))
            for margin in (0, 1, 3):  # a filter box smaller than the warp's window
                old = ref.view_depth(fr["depth"], view, filter_margin=margin)[1]
                assert same(view_depth_filled(fr["depth"], view, filter_margin=margin), old)
                assert same(view_depth(fr["depth"], view, filter_margin=margin)[1], old)
        view = _views(fr)[0]
        for filters in (FilterConfig(spatial=False), FilterConfig(spatial_alpha=0.3, spatial_delta=0.05,
                                                                  spatial_iterations=2)):
            f_old, filled_old = ref.view_depth(fr["depth"], view, filters)
            assert same(view_depth_filled(fr["depth"], view, filters), filled_old)
            assert all(map(same, view_depth(fr["depth"], view, filters), (f_old, filled_old)))


def test_training_input_is_the_old_one_bit_for_bit(frames):
    """preprocess_view (what fsg.train feeds the network) against the old filter, warp and the
    normalisation, for a depth-only and an RGB-D card."""
    for fr in frames:
        for view in _views(fr)[:4]:
            _, filled = ref.view_depth(fr["depth"], view)
            for spec in ({"channels": ["depth"]}, None):
                pre = preprocess_view(fr["rgb"], fr["depth"], view, spec)
                rgb = view.warp_image(fr["rgb"]) if spec is None else None
                assert same(pre.depth_filled, filled)
                assert same(pre.net_input, ref.normalise_input(rgb, filled, spec))


def test_normalisation_is_the_old_one_bit_for_bit(frames):
    rng = np.random.default_rng(2)
    rgb = rng.integers(0, 256, (300, 300, 3), dtype=np.uint8)
    depth = (0.5 + rng.random((300, 300))).astype(np.float32)
    specs = [None, {"channels": ["depth"]}, {"channels": ["b", "depth", "r"]},
             {"channels": ["depth", "r", "g", "b"], "normalisation": {"depth_clip": 0.01}},
             {"channels": ["depth", "depth"]}]
    for spec in specs:
        for img in (rgb, rgb.astype(np.float64) * 0.9, np.dstack([rgb, rgb[..., :1]])):
            assert same(normalise_input(img, depth, spec), ref.normalise_input(img, depth, spec))
        assert same(normalise_input(rgb, depth.astype(np.float64), spec),
                    ref.normalise_input(rgb, depth.astype(np.float64), spec))
    with pytest.raises(PreprocessError, match="needs an RGB image"):
        normalise_input(None, depth)
    with pytest.raises(KeyError):
        normalise_input(rgb, depth, {"channels": ["depth", "nir"]})
    for fr in frames:  # inpainting of real holes
        view = network_view(fr["k"], fr["fitted"], 300, RES)
        warped = ref.warp_depth(view, fr["depth"])
        assert same(inpaint_depth(warped), ref.inpaint(warped))


def test_awkward_depth_gives_the_same_bits_and_errors():
    """NaN, inf, negative and -0.0 readings, a view reaching past the image, a window with no valid
    pixel (inpainting's error) and a frame with none (the frame's error)."""
    rng = np.random.default_rng(3)
    k = CameraIntrinsics(609.7, 608.6, 324.0, 227.5, 640, 480)
    plane = TablePlane((0.05, -0.03, -1.0), 0.9)
    d = (0.9 + rng.normal(0, 0.003, (480, 640))).astype(np.float32)
    for bad in (0.0, np.nan, np.inf, -np.inf, -0.5, -0.0):
        d[rng.random(d.shape) < 0.02] = bad
    for view in (network_view(k, plane, 300, RES), network_view(k, plane, 300, RES, roi_xy=(0, 0)),
                 network_view(k, plane, 300, RES, centre_px=(150.0, 150.0)), network_view(k, plane, 300, None)):
        assert same(view_depth_filled(d, view), ref.view_depth(d, view)[1])
        assert same(view_depth(d, view)[0], ref.view_depth(d, view)[0])
    view = network_view(k, plane, 300, RES)
    x0, y0, x1, y1 = view.source_bbox(8)
    hole = d.copy()
    hole[y0:y1, x0:x1] = 0
    for depth, message in ((hole, "depth has no valid pixel in the crop"),
                           (np.zeros_like(d), "depth image has no valid pixel")):
        for run in (view_depth_filled, lambda *a: ref.view_depth(*a)[1]):
            with pytest.raises(PreprocessError) as e:
                run(depth, view)
            assert str(e.value) == message and e.value.field == "depth"
    small = d[:400, :600]  # not the view's image size: the whole-image path, as before
    assert same(view_depth_filled(small, view), ref.view_depth(small, view)[1])


def test_temporal_filter_and_the_stream_path_are_the_old_one_bit_for_bit(frames):
    rng = np.random.default_rng(1)
    fr = frames[1]
    view = network_view(fr["k"], fr["fitted"], 300, RES)
    for kw in ({}, {"alpha": np.float64(0.3), "delta": 0.01, "persistence": 1}, {"alpha": 0.7, "persistence": 0}):
        new, old, new_full = TemporalFilter(**kw), ref.TemporalFilter(**kw), TemporalFilter(**kw)
        for i in range(6):
            d = fr["depth"] + rng.normal(0, 0.004, fr["depth"].shape).astype(np.float32)
            d[rng.random(d.shape) < 0.08 * (i % 3)] = 0
            d[rng.random(d.shape) < 0.005] = np.nan
            f_old, filled_old = ref.view_depth(d, view, temporal=old)
            assert same(view_depth_filled(d, view, temporal=new), filled_old)
            f_new, filled_new = view_depth(d, view, temporal=new_full)
            assert same(f_new, f_old) and same(filled_new, filled_old)
            assert same(new._state, old._state) and same(new._age, old._age)


# ----------------------------------------------------------------------------- post-processing

def _maps_equal(a, b) -> None:
    assert len(a) == len(b)
    for x, y in zip(a, b, strict=True):
        assert x == y or repr(x) == repr(y)  # dataclasses; NaN fields compare by repr


@pytest.fixture(scope="module")
def network_maps(frames):
    """The shipped FSG network's maps of each frame's centred metric view (CPU provider)."""
    import json

    import onnxruntime as ort

    card = json.loads((SHIPPED / "fsg.json").read_text())
    sess = ort.InferenceSession(str(SHIPPED / "fsg.onnx"), providers=["CPUExecutionProvider"])
    out = []
    for fr in frames:
        view = network_view(fr["k"], fr["fitted"], 300, RES)
        pre = preprocess_view(fr["rgb"], fr["depth"], view, card["input"])
        names = [o.name for o in sess.get_outputs()]
        raw = dict(zip(names, sess.run(None, {"input": pre.net_input[None]}), strict=True))
        out.append((decode_outputs(raw, card["output"]), view, pre.depth_filled, fr, card))
    return out


def test_ranked_grasps_are_the_old_ones_on_real_network_maps(network_maps):
    for maps, view, filled, fr, card in network_maps:
        for top_k in (1, 5, 20):
            _maps_equal(detect_grasps(maps, top_k, card["postprocess"]),
                        ref.detect_grasps(maps, top_k, card["postprocess"]))
            for T in (fr["T"], None):
                _maps_equal(rank_grasps(maps, view, filled, fr["fitted"], T, top_k=top_k,
                                        postprocess=card["postprocess"]),
                            ref17.rank_grasps(maps, view, filled, fr["fitted"], T, top_k=top_k,
                                              postprocess=card["postprocess"]))


def test_ranked_grasps_are_the_old_ones_on_awkward_maps():
    """Non-convex and touching components, plateaus at the border (even-sized windows, whose
    median is a mean of two), NaN and inf in the maps, no maximum above the threshold."""
    rng = np.random.default_rng(7)
    vv, uu = np.mgrid[0:300, 0:300]
    ring = (np.hypot(uu - 150, vv - 150) - 60) ** 2 < 15 ** 2  # non-convex: its centre is outside
    q = np.where(ring, 0.7, 0.0) + np.where((uu < 20) & (vv < 25), 0.9, 0.0) + np.where(uu > 290, 0.5, 0.0)
    q = (q + rng.normal(0, 0.02, q.shape)).astype(np.float32)
    z = np.zeros_like(q)
    sets = [GraspMaps(q, z, (30 + 10 * rng.random(q.shape)).astype(np.float32),
                      (0.02 * rng.random(q.shape)).astype(np.float32), np.cos(q * 3), np.sin(q * 3),
                      (0.01 * rng.random(q.shape)).astype(np.float32))]
    q2 = q.copy()
    q2[140:160, 30:40] = np.nan
    w2 = sets[0].width_px.copy()
    w2[0:3, 0:40] = np.nan
    w2[5, 5] = np.inf
    sets.append(GraspMaps(q2, z, w2, None, z + 1, z))
    sets.append(GraspMaps(np.full_like(q, 0.01), z, z + 30, None, z + 1, z))  # nothing above the threshold
    view = network_view(CameraIntrinsics(609.7, 608.6, 324.0, 227.5, 640, 480), TablePlane((0, 0, -1), 1.0), 300, RES)
    depth = (0.95 + 0.05 * rng.random(q.shape)).astype(np.float32)
    depth[0:2, :] = 0
    for maps in sets:
        for pp in (None, {"plateau_rel": 0.05, "min_distance_px": 3}, {"gaussian_sigma_px": 0}):
            _maps_equal(detect_grasps(maps, 30, pp), ref.detect_grasps(maps, 30, pp))
            _maps_equal(rank_grasps(maps, view, depth, TablePlane((0, 0, -1), 1.0), top_k=30, postprocess=pp),
                        ref.rank_grasps(maps, view, depth, TablePlane((0, 0, -1), 1.0), top_k=30, postprocess=pp))


def test_view_homographies_are_computed_once_and_the_same():
    k = CameraIntrinsics(609.7, 608.6, 324.0, 227.5, 640, 480)
    view = network_view(k, TablePlane((0.1, 0.05, -1.0), 0.8), 300, RES)
    assert same(view.H_vs, ref.H_vs(view)) and same(view.H_sv, np.linalg.inv(ref.H_vs(view)))
    assert view.H_vs is view.H_vs and not view.H_vs.flags.writeable
    u, v = np.array([0.0, 299.0, 17.5]), np.array([0.0, 299.0, 250.25])
    for a, b in zip(view.view_to_source(u, v), ref.view_to_source(view, u, v), strict=True):
        assert same(a, b)


def test_the_warp_reads_nothing_outside_the_window():
    """What the windowed warp rests on: OpenCV's bilinear warp of any view gives no weight to a
    source pixel outside source_bbox(WINDOW_MARGIN) (an image that is 1 only outside it warps to 0),
    for random tilted tables, heights, centres and views reaching past the image border."""
    import cv2
    from fsg.view import WINDOW_MARGIN

    rng = np.random.default_rng(0)
    k = CameraIntrinsics(609.7, 608.6, 324.0, 227.5, 640, 480)
    n = 0
    for _ in range(300):
        tilt, az = np.radians(rng.uniform(0, 40)), rng.uniform(0, 2 * np.pi)
        normal = -np.array([np.sin(tilt) * np.cos(az), np.sin(tilt) * np.sin(az), np.cos(tilt)])
        try:
            view = network_view(k, TablePlane(tuple(normal), rng.uniform(0.45, 1.3)), 300, RES,
                                centre_px=(rng.uniform(100, 540), rng.uniform(100, 380)))
        except ViewError:
            continue
        x0, y0, x1, y1 = view.source_bbox(WINDOW_MARGIN)
        outside = np.ones((k.height, k.width), np.float32)
        outside[y0:y1, x0:x1] = 0
        seen = cv2.warpPerspective(outside, view.H_vs, (300, 300), flags=cv2.INTER_LINEAR,
                                   borderMode=cv2.BORDER_CONSTANT, borderValue=0)
        assert seen.max() == 0
        n += 1
    assert n > 100
