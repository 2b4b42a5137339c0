"""The uncompressed upload formats through the real app under uvicorn with the shipped FSG model:
fsg.grasp_client sending rgb as .npy uint8 and depth as .npy uint16 (z16) gets the answer the PNG
upload of the same frame gets, value for value; a malformed .npy part is a 4xx naming it."""

from __future__ import annotations

import numpy as np
import pytest
from fsg.geometry import CameraIntrinsics, PinholeCamera
from fsg.grasp_client import GraspClient

from .helpers import D435, SHIPPED, T_WORLD_CAMERA, box_scene, files_for, npy_bytes, png_depth


@pytest.fixture(scope="module")
def shipped(make_server):
    if not (SHIPPED / "fsg.onnx").exists():
        pytest.skip("no shipped models/fsg.onnx")
    srv = make_server(models_dir=SHIPPED, models=["fsg"], provider="cpu", precision="fp32")
    with GraspClient(srv.url, timeout=120) as c:
        yield c


@pytest.fixture(scope="module")
def frame():
    rgb, depth = box_scene(seed=2, box=(280, 190, 350, 250))
    k = D435
    cam = PinholeCamera(CameraIntrinsics(k["fx"], k["fy"], k["cx"], k["cy"], 640, 480, k["depth_scale"]),
                        np.array(T_WORLD_CAMERA, float))
    return rgb, depth, cam


def _answer(r: dict) -> dict:
    """The answer less what differs between any two requests (request id, timings)."""
    return {k: v for k, v in r.items() if k not in ("request_id", "timings_ms")}


@pytest.mark.parametrize("depth_pair", [("png", "npy16"), ("npy", "npy")])
def test_npy_upload_answers_as_the_png_upload(shipped, frame, depth_pair):
    """rgb PNG vs .npy with the depth as a 16-bit PNG vs a uint16 .npy (the same millimetres), and
    with the depth as float32 metres both times."""
    rgb, depth, cam = frame
    png_depth_format, npy_depth_format = depth_pair
    sent: list[bytes] = []
    shipped._http.event_hooks["request"] = [lambda req: sent.append(req.read())]
    try:
        want = shipped.grasp(rgb, depth, cam, top_k=5, rgb_format="png", depth_format=png_depth_format)
        got = shipped.grasp(rgb, depth, cam, top_k=5, rgb_format="npy", depth_format=npy_depth_format)
    finally:
        shipped._http.event_hooks["request"] = []
    assert b'filename="rgb.png"' in sent[0] and b'filename="rgb.npy"' in sent[1]  # what grasp() passed on
    assert (b"\x93NUMPY" in sent[0]) == (png_depth_format == "npy") and b"\x93NUMPY" in sent[1]
    assert want["grasps"] and want["grasps"][0]["world"] is not None
    assert _answer(got) == _answer(want)  # floats compared exactly (JSON keeps every bit)


def test_bad_npy_parts_through_the_app(shipped, frame):
    rgb, depth, _ = frame
    http = shipped._http
    z16 = npy_bytes(np.round(depth / 0.001).astype(np.uint16))

    def post(rgb_bytes, depth_bytes):
        r = http.post("/grasp", params={"model": "fsg"}, files=files_for(rgb_bytes, depth_bytes, D435, "d.npy"))
        return r.status_code, r.json()["error"]

    status, e = post(npy_bytes(rgb.astype(np.float32)), z16)
    assert status == 422 and e["field"] == "rgb" and "uint8" in e["message"], e
    status, e = post(npy_bytes(rgb[..., :2].copy()), z16)
    assert status == 422 and e["field"] == "rgb" and "3 channels" in e["message"], e
    status, e = post(npy_bytes(rgb), npy_bytes(depth.astype(np.float16)))
    assert status == 422 and e["field"] == "depth" and "uint16" in e["message"], e
    status, e = post(npy_bytes(rgb), z16[:-10])
    assert status == 422 and e["field"] == "depth" and "payload" in e["message"], e
    hdr = b"{'descr': '|u1', 'fortran_order': False, 'shape': (100000, 100000, 3), }"
    bomb = b"\x93NUMPY\x01\x00" + (len(hdr) + 1).to_bytes(2, "little") + hdr + b"\n"
    status, e = post(bomb, png_depth(depth))
    assert status == 413 and e["field"] == "rgb" and "pixels" in e["message"], e
