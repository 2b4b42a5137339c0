"""execute=true: the top grasp goes out as a GraspPlan on Zenoh fsg/<cell>/plans (real peers on loopback)."""

from __future__ import annotations

import queue
import time

import httpx
import pytest
from fsg import keys
from fsg.net import free_port
from fsg.schemas import GraspPlan, loads

from .helpers import D435, T_WORLD_CAMERA, files_for, zenoh_peer


@pytest.fixture(scope="module")
def zenoh_server(make_server):
    """The service publishing plans, and a peer with an executor's liveliness token (issue 16:
    execute=true needs a live executor)."""
    port = free_port()
    srv = make_server(execute_enabled=True, cell="testcell", zenoh_listen=[f"tcp/127.0.0.1:{port}"])
    srv.zenoh_port = port
    with zenoh_peer(connect_port=port) as z:
        token = z.liveliness().declare_token(keys.executor_liveliness("testcell", "exec1"))
        wait_for(lambda: srv.app.state.fsg.publisher.executors_alive == ["exec1"])
        yield srv
        token.undeclare()
    srv.stop()


def wait_for(cond, timeout: float = 20.0) -> None:
    t0 = time.time()
    while not cond():
        assert time.time() - t0 < timeout, "condition not reached"
        time.sleep(0.05)


def test_execute_publishes_plan(zenoh_server, scene):
    srv = zenoh_server
    ready = httpx.get(srv.url + "/readyz", timeout=10).json()
    assert ready["ready"] and ready["zenoh"] == {"enabled": True, "connected": True, "error": None,
                                                 "executors_alive": 1}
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


def test_execute_without_a_live_executor_is_503(make_server, scene):
    """Issue 16: no executor's liveliness token, no job id nobody receives."""
    port = free_port()
    srv = make_server(execute_enabled=True, cell="lonely", zenoh_listen=[f"tcp/127.0.0.1:{port}"])
    cam = {**D435, "T_world_camera": T_WORLD_CAMERA}
    files = files_for(scene["rgb_png"], scene["depth_png"], cam)
    r = httpx.post(srv.url + "/grasp", params={"execute": "true"}, files=files, timeout=30)
    assert r.status_code == 503 and int(r.headers["retry-after"]) >= 1
    e = r.json()["error"]
    assert e["code"] == "no_executor" and e["field"] == "execute" and "fsg/lonely/executor/*" in e["message"]
    with zenoh_peer(connect_port=port) as z:
        token = z.liveliness().declare_token(keys.executor_liveliness("lonely", "e1"))
        wait_for(lambda: srv.app.state.fsg.publisher.executors_alive == ["e1"])
        r = httpx.post(srv.url + "/grasp", params={"execute": "true"}, files=files, timeout=30)
        assert r.status_code == 200 and r.json()["job_id"]
        token.undeclare()
        wait_for(lambda: srv.app.state.fsg.publisher.executors_alive == [])
    r = httpx.post(srv.url + "/grasp", params={"execute": "true"}, files=files, timeout=30)
    assert r.status_code == 503 and r.json()["error"]["code"] == "no_executor"
    srv.stop()


def test_the_publisher_follows_the_router_gone_and_back(make_server):
    """Issue 16: a client of a router reports disconnected (readiness 503) while the router is gone,
    and reconnects by itself when it returns on the same endpoint."""
    import zenoh
    from fsg.zenoh_config import zenoh_config

    port = free_port()
    ep = f"tcp/127.0.0.1:{port}"

    def router():
        return zenoh.open(zenoh_config("router", None, [ep], False))

    r1 = router()
    srv = make_server(execute_enabled=True, cell="rc", zenoh_mode="client", zenoh_connect=[ep])
    try:
        wait_for(lambda: httpx.get(srv.url + "/readyz", timeout=10).status_code == 200)
        r1.close()
        wait_for(lambda: httpx.get(srv.url + "/readyz", timeout=10).status_code == 503, 30)
        body = httpx.get(srv.url + "/readyz", timeout=10).json()
        assert body["zenoh"]["connected"] is False and body["ready"] is False
        r2 = router()
        try:
            wait_for(lambda: httpx.get(srv.url + "/readyz", timeout=10).status_code == 200, 60)
        finally:
            r2.close()
    finally:
        srv.stop()


def test_the_publisher_opens_once_a_router_appears_after_start_up(make_server):
    """No router at start-up: not ready, the session is retried in the background until it opens."""
    import zenoh
    from fsg.zenoh_config import zenoh_config

    ep = f"tcp/127.0.0.1:{free_port()}"
    srv = make_server(wait_ready=False, execute_enabled=True, cell="late", zenoh_mode="client", zenoh_connect=[ep])
    try:
        wait_for(lambda: httpx.get(srv.url + "/readyz", timeout=10).json()["models_loaded"])
        body = httpx.get(srv.url + "/readyz", timeout=10).json()
        assert body["ready"] is False and body["zenoh"]["error"].startswith("zenoh:")
        r = zenoh.open(zenoh_config("router", None, [ep], False))
        try:
            wait_for(lambda: httpx.get(srv.url + "/readyz", timeout=10).status_code == 200, 30)
            assert httpx.get(srv.url + "/readyz", timeout=10).json()["zenoh"]["error"] is None
        finally:
            r.close()
    finally:
        srv.stop()
