"""Grasps over Zenoh (issue 18 item 3): the service's queryable fsg/<cell>/grasp on real loopback
peers (free ports, multicast scouting off), the shipped models on onnxruntime, a real camera node
replaying a recorded frame. The Zenoh answer equals POST /grasp's for the same frame; every bad
query gets the HTTP error body naming its field."""

from __future__ import annotations

import json

import httpx
import numpy as np
import pytest
from fsg import keys
from fsg.frames import RGBDFrame, encode_frame
from fsg.geometry import CameraIntrinsics
from fsg.grasp_query import GraspNoReply, GraspQueryError, ZenohGraspClient
from fsg.net import free_port
from fsg.schemas import GraspResponse

from .helpers import (
    D435,
    SHIPPED,
    T_WORLD_CAMERA,
    box_scene,
    files_for,
    npy_bytes,
    png_rgb,
    zenoh_peer,
)

CELL = "zcell"
PLANE = [0.0, 0.0, 1.0, -1.0]  # z = 1 m in the camera frame


@pytest.fixture(scope="module")
def zsrv(make_server, tmp_path_factory):
    """The service on the shipped FSG model with the grasp queryable on a listening peer, and a
    camera node (replay driver, one recorded frame) connected to it."""
    if not (SHIPPED / "fsg.onnx").exists():
        pytest.skip("no shipped models")
    from fsg.camera.node import CameraNode, zenoh_config
    from fsg.camera.replay import ReplaySource, write_frame

    port = free_port()
    srv = make_server(models_dir=SHIPPED, models=["fsg"], cell=CELL, grasp_queryable=True, replica_id="r1",
                      zenoh_listen=[f"tcp/127.0.0.1:{port}"], camera_timeout_s=1.0)
    rgb, depth = box_scene(seed=4)
    rep = tmp_path_factory.mktemp("replay")
    k = CameraIntrinsics(D435["fx"], D435["fy"], D435["cx"], D435["cy"], 640, 480, 0.001)
    write_frame(rep / "000000", RGBDFrame(rgb, depth, k, np.array(T_WORLD_CAMERA, float), tuple(PLANE)))
    node = CameraNode(ReplaySource(rep, "cam0", fps=10), CELL, "cam0",
                      zenoh_config("peer", connect=[f"tcp/127.0.0.1:{port}"])).start()
    assert node.wait_streaming(10.0)
    srv.zenoh_port, srv.replay = port, rep / "000000"
    yield srv
    node.stop()


@pytest.fixture(scope="module")
def zc(zsrv):
    with zenoh_peer(connect_port=zsrv.zenoh_port) as s:
        c = ZenohGraspClient(s, CELL)
        _wait_served(c)
        yield c


def _wait_served(c: ZenohGraspClient, tries: int = 100) -> None:
    """Until the peers have met (a query before that finds no queryable)."""
    for _ in range(tries):
        try:
            c.grasp("cam0", timeout=5.0)
            return
        except GraspNoReply:
            continue
    raise AssertionError("the grasp queryable never answered")


def _same(a: dict, b: dict) -> None:
    """Two answers agree on everything but the request id and the timings."""
    for d in (a, b):
        GraspResponse.model_validate(d)
    strip = ("request_id", "timings_ms")
    assert {k: v for k, v in a.items() if k not in strip} == {k: v for k, v in b.items() if k not in strip}


def test_a_frame_over_zenoh_gets_the_grasps_of_http(zsrv, zc):
    rgb, depth = box_scene(seed=7)
    cam = {**D435, "T_world_camera": T_WORLD_CAMERA, "table_plane": PLANE}
    r = httpx.post(zsrv.url + "/grasp", params={"top_k": 4, "model": "fsg"}, timeout=60,
                   files=files_for(png_rgb(rgb), npy_bytes(depth), cam, "depth.npy"))
    assert r.status_code == 200, r.text
    k = CameraIntrinsics(D435["fx"], D435["fy"], D435["cx"], D435["cy"], 640, 480, 0.001)
    frame = RGBDFrame(rgb, depth, k, np.array(T_WORLD_CAMERA, float), tuple(PLANE), camera_id="cam7")
    answer, replica = zc.grasp_reply(frame=frame, top_k=4, model="fsg", timeout=30)
    assert replica == "r1"
    assert len(answer["grasps"]) == 4 and answer["grasps"][0]["world"] is not None
    _same(answer, r.json())


def test_a_camera_id_query_ranks_the_cameras_latest_frame(zsrv, zc):
    files = files_for((zsrv.replay / "rgb.png").read_bytes(), (zsrv.replay / "depth.png").read_bytes(),
                      (zsrv.replay / "camera.json").read_text())
    r = httpx.post(zsrv.url + "/grasp", params={"top_k": 3}, files=files, timeout=60)
    assert r.status_code == 200, r.text
    answer = zc.grasp("cam0", top_k=3, timeout=30)
    assert len(answer["grasps"]) == 3
    _same(answer, r.json())
    # `avoid` over Zenoh as over HTTP: the top grasp's pixel avoided, the answers agree again
    top = answer["grasps"][0]["pixel"]
    opts = {"avoid": f"{top['x']:.1f},{top['y']:.1f}", "avoid_radius_m": 0.04}
    r = httpx.post(zsrv.url + "/grasp", params={"top_k": 3, **opts}, files=files, timeout=60)
    assert r.status_code == 200, r.text
    away = zc.grasp("cam0", top_k=3, timeout=30, **opts)
    _same(away, r.json())
    assert all((g["pixel"]["x"], g["pixel"]["y"]) != (top["x"], top["y"]) for g in away["grasps"])


def test_the_executor_client_asks_for_grasps_over_zenoh(zsrv, zc):
    from fsg_executor.client import ExecutorClient

    with ExecutorClient(cell=CELL, session=zc.session) as ec:
        answer = ec.grasp("cam0", top_k=2, timeout=30)
    assert len(answer["grasps"]) == 2 and answer["model"]["name"] == "fsg"


def _raw_error(session, payload: bytes, attachment: bytes | None = None) -> dict:
    """The error reply's payload of one raw query (JSON)."""
    for r in session.get(keys.grasp(CELL), payload=payload, attachment=attachment, timeout=30):
        assert r.ok is None, "expected an error reply"
        return json.loads(r.err.payload.to_bytes())
    raise AssertionError("no reply")


@pytest.mark.parametrize("payload, code, field", [
    ({"camera_id": "cam0", "topk": 3}, "invalid_parameter", "topk"),
    ({"camera_id": "cam0", "top_k": 0}, "invalid_parameter", "top_k"),
    ({"camera_id": "cam0", "top_k": "many"}, "invalid_parameter", "top_k"),
    ({"top_k": 3}, "invalid_parameter", "camera_id"),
    ({"camera_id": "a/b"}, "invalid_parameter", "camera_id"),
    ({"camera_id": "cam0", "model": "nope"}, "unknown_model", "model"),
    ({"camera_id": "cam0", "execute": True}, "execute_disabled", "execute"),
    ({"camera_id": "cam0", "roi": "1,2,3"}, "invalid_roi", "roi"),
    ({"camera_id": "cam0", "avoid": "1;2"}, "invalid_avoid", "avoid"),
    ({"camera_id": "cam0", "avoid": "300,200", "avoid_radius_m": 0}, "invalid_parameter", "avoid_radius_m"),
    ([1, 2], "invalid_parameter", "payload"),
])
def test_bad_options_get_the_http_error_body_naming_the_field(zc, payload, code, field):
    body = _raw_error(zc.session, json.dumps(payload).encode())
    assert set(body) == {"error"} and set(body["error"]) == {"code", "message", "field"}
    assert body["error"]["code"] == code and body["error"]["field"] == field
    assert body["error"]["message"].startswith(field)


def test_bad_payloads_and_attachments_name_them(zc):
    assert _raw_error(zc.session, b"hello")["error"]["field"] == "payload"  # not JSON, not a frame
    e = _raw_error(zc.session, b"FSGF" + b"\0" * 40)["error"]
    assert (e["code"], e["field"]) == ("invalid_frame", "payload") and "header" in e["message"]
    rgb, depth = box_scene(seed=1)
    frame = encode_frame(RGBDFrame(rgb, depth, CameraIntrinsics(600, 600, 320, 240, 640, 480, 0.001)))
    e = _raw_error(zc.session, frame, b"{not json")["error"]
    assert (e["code"], e["field"]) == ("invalid_parameter", "attachment")
    e = _raw_error(zc.session, frame, json.dumps({"top_k": 99}).encode())["error"]
    assert e["field"] == "top_k"
    with pytest.raises(GraspQueryError) as ei:  # the client raises the same
        zc.grasp(frame=frame, top_k=51)
    assert ei.value.code == "invalid_parameter" and ei.value.field == "top_k"


def test_a_camera_that_does_not_answer_is_a_timeout_naming_camera_id(zc):
    with pytest.raises(GraspQueryError) as ei:
        zc.grasp("cam9", timeout=30)  # the service waits camera_timeout_s (1 s) for it
    assert ei.value.code == "camera_timeout" and ei.value.field == "camera_id" and "cam9" in ei.value.message


def test_a_cell_without_a_service_gets_no_reply(zc):
    c = ZenohGraspClient(zc.session, "nocell")
    with pytest.raises(GraspNoReply):
        c.grasp("cam0", timeout=2.0)
    with pytest.raises(ValueError, match="camera_id or frame"):
        c.grasp()


def _grasps_returned(url: str) -> float:
    for line in httpx.get(url + "/metrics", timeout=10).text.splitlines():
        if line.startswith('fsg_grasps_returned_total{model="fsg"}'):
            return float(line.split()[-1])
    return 0.0


def test_queries_count_in_the_services_metrics(zsrv, zc):
    before = _grasps_returned(zsrv.url)
    answer = zc.grasp("cam0", top_k=2, timeout=30)
    assert _grasps_returned(zsrv.url) == before + len(answer["grasps"]) == before + 2


def test_a_device_filtered_frame_skips_the_services_filters_over_zenoh_too(zsrv, zc):
    rgb, depth = box_scene(seed=8)
    cam = {**D435, "T_world_camera": T_WORLD_CAMERA, "table_plane": PLANE, "depth_filtered": True}
    r = httpx.post(zsrv.url + "/grasp", params={"top_k": 3}, timeout=60,
                   files=files_for(png_rgb(rgb), npy_bytes(depth), cam, "depth.npy"))
    assert r.status_code == 200, r.text
    k = CameraIntrinsics(D435["fx"], D435["fy"], D435["cx"], D435["cy"], 640, 480, 0.001)
    frame = RGBDFrame(rgb, depth, k, np.array(T_WORLD_CAMERA, float), tuple(PLANE), depth_filtered=True)
    _same(zc.grasp(frame=frame, top_k=3, timeout=30), r.json())
    frame.depth_filtered = False  # the service's spatial filter on again: another answer
    assert zc.grasp(frame=frame, top_k=3, timeout=30)["grasps"] != r.json()["grasps"]
