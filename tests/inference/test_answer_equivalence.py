"""The service's answer after issue 14's speed work is the old pipeline's answer, value for value:
POST /grasp to the real app under uvicorn with the shipped FSG model (onnxruntime, CPU provider,
1 thread) against the frozen old pre- and post-processing (tests/core/reference_pipeline.py) on
the same session settings, for rendered frames (PyBullet, fuzzy sensor) sent as PNGs, with and
without a camera pose, and a stream (temporal filter and the stream's cached table plane)."""

from __future__ import annotations

import json
import sys
from pathlib import Path

import cv2
import httpx
import numpy as np
import pytest

from .helpers import SHIPPED, files_for, png_depth, png_rgb

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "core"))
import reference_pipeline as ref  # noqa: E402
import reference_session17 as ref17  # noqa: E402

pytest.importorskip("pybullet")


@pytest.fixture(scope="module")
def frames():
    from fsg.sim.objects import object_library
    from fsg.sim.randomise import fixed_draw
    from fsg.sim.scene import SimWorld

    specs = object_library("test")
    out = []
    with SimWorld(seed=0) as w:
        for i, kw in enumerate(({"height_m": 1.0}, {"height_m": 0.7, "tilt_deg": 25.0})):
            w.reset()
            w.apply_draw(fixed_draw(np.random.default_rng(0), "fuzzy", **kw))
            w.spawn(specs[3 * i:3 * i + 3], np.random.default_rng(i + 1))
            f = w.capture(np.random.default_rng(i + 2))
            k = f.camera.intrinsics
            cam = {"fx": k.fx, "fy": k.fy, "cx": k.cx, "cy": k.cy, "depth_scale": 0.001,
                   "T_world_camera": np.asarray(f.camera.T_world_camera).tolist()}
            out.append({"rgb_png": png_rgb(f.rgb), "depth_png": png_depth(f.depth), "camera": cam})
    return out


@pytest.fixture(scope="module")
def shipped(make_server):
    srv = make_server(models_dir=SHIPPED, models=["fsg"], provider="cpu", precision="fp32")
    from fsg.ort_session import make_session

    sess, _, _ = make_session(SHIPPED / "fsg.onnx", "cpu", "fp32", 1)
    card = json.loads((SHIPPED / "fsg.json").read_text())
    with httpx.Client(base_url=srv.url, timeout=120) as c:
        yield c, sess, card


def _normalise(card: dict):
    """The old pipeline knew only the GG-CNN colour normalisation; a card with another one (session
    10's "standardise") is normalised by fsg.preprocess, whose own tests pin it (invariances in
    tests/core/test_pre_postprocess.py), so the rest of the pipeline is still compared to the old."""
    from fsg.preprocess import DEFAULT_INPUT_SPEC, normalise_input, rgb_normalisation

    old = rgb_normalisation(card["input"]) == DEFAULT_INPUT_SPEC["normalisation"]["rgb"]
    return ref.normalise_input if old else normalise_input


def _old_answer(frame: dict, sess, card: dict, top_k: int, temporal=None, plane=None, pose: bool = True):
    """What the pipeline answered before issue 14's work (pipeline.run_grasp at commit 1382153)."""
    from fsg.geometry import CameraIntrinsics
    from fsg.postprocess import decode_outputs
    from fsg.preprocess import ensure_plane
    from fsg.view import card_resolution, network_view
    from fsg.wire import grasp_out

    cam = frame["camera"]
    depth = ref.decode_depth_png(frame["depth_png"], cam["depth_scale"])
    rgb = cv2.cvtColor(cv2.imdecode(np.frombuffer(frame["rgb_png"], np.uint8), cv2.IMREAD_UNCHANGED),
                       cv2.COLOR_BGR2RGB)
    h, w = depth.shape
    k = CameraIntrinsics(cam["fx"], cam["fy"], cam["cx"], cam["cy"], w, h, cam["depth_scale"])
    d = temporal(depth) if temporal is not None else depth
    if plane is None:
        s = 4
        sub = d[::s, ::s]
        ks = CameraIntrinsics(k.fx / s, k.fy / s, k.cx / s, k.cy / s, sub.shape[1], sub.shape[0], k.depth_scale)
        plane = ensure_plane(sub, ks, None, max_points=2000, iterations=60)
    view = network_view(k, plane, card["input"]["size"], card_resolution(card["input"]))
    _, filled = ref.view_depth(d, view)
    x = _normalise(card)(view.warp_image(rgb), filled, card["input"])
    names = [o.name for o in sess.get_outputs()]
    outs = {n: o[0, 0] for n, o in zip(names, sess.run(names, {"input": x[None]}), strict=True)}
    T = np.asarray(cam["T_world_camera"], np.float64) if pose else None
    ranked = ref17.rank_grasps(decode_outputs(outs, card["output"]), view, filled, plane, T, top_k=top_k,
                               postprocess=card["postprocess"])  # with session 17's two changes
    return {"grasps": [g.model_dump(mode="json") for g in map(grasp_out, ranked)],
            "table_depth_m": ranked[0].table_depth_m}, plane


def _post(client, frame, top_k=5, pose=True, stream=None) -> dict:
    cam = dict(frame["camera"])
    if not pose:
        cam.pop("T_world_camera")
    params = {"model": "fsg", "top_k": top_k, **({"stream": stream} if stream else {})}
    r = client.post("/grasp", files=files_for(frame["rgb_png"], frame["depth_png"], cam), params=params)
    assert r.status_code == 200, r.text
    return r.json()


def test_answer_is_the_old_pipelines_value_for_value(shipped, frames):
    client, sess, card = shipped
    for frame in frames:
        for top_k, pose in ((5, True), (20, False)):
            got = _post(client, frame, top_k, pose)
            want, _ = _old_answer(frame, sess, card, top_k, pose=pose)
            assert got["grasps"] == want["grasps"]  # floats compared exactly (JSON keeps every bit)
            assert got["table_depth_m"] == want["table_depth_m"] and got["grasps"]


def test_stream_answers_are_the_old_pipelines(shipped, frames):
    """Three frames of one stream: the temporal filter's state and the stream's table plane, fitted
    on the first frame and kept, give the old answers."""
    client, sess, card = shipped
    rng = np.random.default_rng(0)
    base = frames[1]
    depth = cv2.imdecode(np.frombuffer(base["depth_png"], np.uint8), cv2.IMREAD_UNCHANGED)
    temporal, plane = ref.TemporalFilter(), None
    for i in range(3):
        noisy = depth.astype(np.int32) + rng.integers(-3, 4, depth.shape)
        noisy[rng.random(depth.shape) < 0.05] = 0
        frame = {**base, "depth_png": cv2.imencode(".png", np.clip(noisy, 0, 65535).astype(np.uint16))[1].tobytes()}
        got = _post(client, frame, 5, True, stream="equivalence")
        want, plane = _old_answer(frame, sess, card, 5, temporal=temporal, plane=plane)
        assert got["grasps"] == want["grasps"] and got["table_depth_m"] == want["table_depth_m"], i


def test_depth_png_decode_is_the_old_one_bit_for_bit(frames):
    from fsg_inference.decode import decode_depth

    for frame in frames:
        for scale in (0.001, 0.0001, 0.00025):
            data = frame["depth_png"]
            new, old = decode_depth(data, scale, 1 << 24), ref.decode_depth_png(data, scale)
            assert new.dtype == old.dtype == np.float32 and new.tobytes() == old.tobytes()


def test_depth_npy_decode_is_the_old_one_bit_for_bit():
    import io

    from fsg_inference.decode import _npy_header, decode_depth

    from .helpers import box_scene

    _, depth = box_scene(seed=3)
    for bad in (np.nan, np.inf, -np.inf, -0.25, -0.0):
        depth[np.random.default_rng(0).random(depth.shape) < 0.01] = bad
    for arr in (depth, np.asfortranarray(depth)):
        buf = io.BytesIO()
        np.save(buf, arr, allow_pickle=False)
        data = buf.getvalue()
        shape, fortran, _, offset = _npy_header(data, "depth")
        new, old = decode_depth(data, 0.001, 1 << 24), ref.decode_depth_npy(data, offset, shape, fortran)
        assert new.flags.c_contiguous and new.dtype == old.dtype and new.tobytes() == old.tobytes()
