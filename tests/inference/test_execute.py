"""execute=true: the top grasp goes out as a GraspPlan on Zenoh fsg/<cell>/plans (real peers on loopback)."""

from __future__ import annotations

import queue
import time

import httpx
import pytest
from conftest import D435, T_WORLD_CAMERA, files_for, free_port, zenoh_peer
from fsg import keys
from fsg.schemas import GraspPlan, loads


@pytest.fixture(scope="module")
def zenoh_server(make_server):
    port = free_port()
    srv = make_server(execute_enabled=True, cell="testcell", zenoh_listen=[f"tcp/127.0.0.1:{port}"])
    srv.zenoh_port = port
    yield srv
    srv.stop()


def test_execute_publishes_plan(zenoh_server, scene):
    srv = zenoh_server
    ready = httpx.get(srv.url + "/readyz", timeout=10).json()
    assert ready["ready"] and ready["zenoh"] == {"enabled": True, "connected": True, "error": None}
    got: queue.Queue = queue.Queue()
    with zenoh_peer(connect_port=srv.zenoh_port) as z:
        sub = z.declare_subscriber(keys.plans("testcell"), lambda s: got.put(bytes(s.payload.to_bytes())))
        cam = {**D435, "T_world_camera": T_WORLD_CAMERA}
        files = files_for(scene["rgb_png"], scene["depth_png"], cam)
        deadline = time.time() + 20
        plan = None
        while plan is None and time.time() < deadline:  # the peers may need a moment to connect
            r = httpx.post(srv.url + "/grasp", params={"execute": "true", "top_k": 2}, files=files, timeout=30)
            assert r.status_code == 200, r.text
            body = r.json()
            assert body["job_id"]
            try:
                while True:
                    p = loads(GraspPlan, got.get(timeout=1.0))
                    if p.job_id == body["job_id"]:
                        plan = p
                        break
            except queue.Empty:
                continue
        sub.undeclare()
    assert plan is not None, "no GraspPlan received on the plans key"
    top = body["grasps"][0]
    assert plan.cell == "testcell" and plan.request_id == body["request_id"] and plan.source == "fsg"
    assert plan.grasp.x == pytest.approx(top["world"]["x"]) and plan.grasp.y == pytest.approx(top["world"]["y"])
    assert plan.grasp.width_m == pytest.approx(top["world"]["width_m"])
    assert plan.heights.predicted_m == pytest.approx(top["height"]["predicted_m"])
    assert plan.frame.table_z_m == pytest.approx(0.0, abs=0.01)
    assert plan.frame.T_world_camera == T_WORLD_CAMERA


def test_execute_without_extrinsic_is_refused(zenoh_server, scene):
    r = httpx.post(zenoh_server.url + "/grasp", params={"execute": "true"}, timeout=30,
                   files=files_for(scene["rgb_png"], scene["depth_png"], scene["camera"]))
    assert r.status_code == 422
    e = r.json()["error"]
    assert e["field"] == "camera.T_world_camera" and "execute" in e["message"]


def test_no_plan_without_execute(zenoh_server, scene):
    cam = {**D435, "T_world_camera": T_WORLD_CAMERA}
    r = httpx.post(zenoh_server.url + "/grasp", timeout=30, files=files_for(scene["rgb_png"], scene["depth_png"], cam))
    assert r.status_code == 200 and r.json()["job_id"] is None
