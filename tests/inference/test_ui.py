"""The operator's page /ui and the offline /docs, /redoc against the real app under uvicorn on
loopback, with a fake cell on a real Zenoh peer (ui_cell.py): the server-sent events relay real
Zenoh status puts; the frame, the plan, stop and the API key work as the page uses them."""

from __future__ import annotations

import json
import queue
import re
import threading
import time

import cv2
import httpx
import numpy as np
import pytest
from fsg.net import free_port
from fsg.schemas import ErrorResponse, GraspResponse, StatusEvent

from .helpers import D435, T_WORLD_CAMERA, files_for, npy_bytes, png_rgb
from .ui_cell import CELL, fake_cell, scene_frame

KEY = "ui-test-key"


@pytest.fixture(scope="module")
def cell_server(make_server):
    port = free_port()
    with fake_cell(port) as cell:
        srv = make_server(execute_enabled=True, cell=CELL, zenoh_connect=[f"tcp/127.0.0.1:{port}"], api_key=KEY)
        srv.cell = cell
        srv.headers = {"X-API-Key": KEY}
        yield srv
        srv.stop()


def _assets(html: str) -> list[str]:
    return re.findall(r"""(?:src|href)\s*=\s*["']([^"']+)["']""", html)


@pytest.mark.parametrize("page", ["/docs", "/redoc"])
def test_docs_serve_their_assets_locally(server, page):
    r = httpx.get(server.url + page, timeout=10)
    assert r.status_code == 200
    urls = _assets(r.text) + re.findall(r"""url:\s*['"]([^'"]+)['"]""", r.text)
    assert urls, r.text
    for u in urls:
        assert u.startswith("/") and not u.startswith("//"), f"{page} references a non-local asset {u}"
    js = [u for u in urls if u.endswith(".js")]
    assert js, "no script"
    for u in urls:
        if u == "/openapi.json" or u.startswith("/docs/static/"):
            a = httpx.get(server.url + u, timeout=10)
            assert a.status_code == 200 and len(a.content) > 1000, u


def test_openapi_has_a_real_answer_and_error_examples(server):
    spec = httpx.get(server.url + "/openapi.json", timeout=10).json()
    op = spec["paths"]["/grasp"]["post"]
    ans = op["responses"]["200"]["content"]["application/json"]["examples"]["answer"]["value"]
    GraspResponse.model_validate(ans)
    assert ans["grasps"] and ans["grasps"][0]["world"] is not None
    for status in ("401", "413", "415", "422", "503"):
        exs = op["responses"][status]["content"]["application/json"]["examples"]
        for ex in exs.values():
            ErrorResponse.model_validate(ex["value"])
    assert "example" in spec["components"]["schemas"]["ErrorResponse"]
    assert "T_world_camera" in op["requestBody"]["content"]["multipart/form-data"]["schema"]["properties"][
        "camera"]["example"]


def test_page_and_assets_are_local_and_open_but_the_api_needs_the_key(cell_server):
    srv = cell_server
    r = httpx.get(srv.url + "/ui", timeout=10)
    assert r.status_code == 200 and "text/html" in r.headers["content-type"]
    urls = _assets(r.text)
    assert {"/ui/static/ui.js", "/ui/static/ui.css"} <= set(urls)
    for u in urls:
        assert u.startswith("/ui/static/"), u
        assert httpx.get(srv.url + u, timeout=10).status_code == 200
    assert httpx.get(srv.url + "/ui/api/state", timeout=10).status_code == 401
    assert httpx.get(srv.url + "/ui/api/events", timeout=10).status_code == 401
    assert httpx.get(srv.url + "/ui/api/state", headers=srv.headers, timeout=10).status_code == 200


def test_frame_state_plan_and_stop(cell_server):
    srv, cell, h = cell_server, cell_server.cell, cell_server.headers
    info = httpx.get(srv.url + "/ui/api/frame", headers=h, timeout=20).json()
    assert (info["width"], info["height"], info["camera_id"]) == (640, 480, "cam0")
    png = httpx.get(srv.url + "/ui/api/frame/rgb.png", headers=h, timeout=10).content
    rgb = cv2.cvtColor(cv2.imdecode(np.frombuffer(png, np.uint8), cv2.IMREAD_COLOR), cv2.COLOR_BGR2RGB)
    assert np.array_equal(rgb, cell.frame.rgb)
    depth = cv2.imdecode(np.frombuffer(httpx.get(srv.url + "/ui/api/frame/depth.png", headers=h, timeout=10).content,
                                       np.uint8), cv2.IMREAD_COLOR)
    assert depth.shape == (480, 640, 3) and depth[230, 320].tolist() != depth[20, 20].tolist()  # box vs table

    st = httpx.get(srv.url + "/ui/api/state", headers=h, timeout=10).json()
    assert st["alive"] == ["ex0"] and st["states"][0]["state"] == "idle" and st["cell"] == CELL

    served = cell.frames_served
    res = httpx.post(srv.url + "/ui/api/plan", headers=h, timeout=30).json()
    assert cell.frames_served == served + 1  # a fresh frame for each plan
    ans = GraspResponse.model_validate(res["answer"])
    assert ans.grasps and ans.job_id is None and cell.plans.empty()  # no motion
    # the same grasps as POST /grasp of that frame (the random-weight test model ranks them anywhere)
    cam = {**D435, "T_world_camera": T_WORLD_CAMERA}
    direct = httpx.post(srv.url + "/grasp", headers=h, timeout=30,
                        files=files_for(png_rgb(cell.frame.rgb), npy_bytes(cell.frame.depth), cam)).json()
    assert [v for g in ans.grasps for v in (g.pixel.x, g.pixel.y)] == pytest.approx(
        [v for g in direct["grasps"] for v in (g["pixel"]["x"], g["pixel"]["y"])])
    assert res["frame"]["seq"] == info["seq"] + 1

    r = httpx.post(srv.url + "/ui/api/stop", headers=h, json={}, timeout=10)
    assert r.status_code == 422 and r.json()["error"]["code"] == "not_confirmed"
    r = httpx.post(srv.url + "/ui/api/stop", headers=h, json={"confirm": True}, timeout=10)
    assert r.status_code == 200
    cmd = cell.controls.get(timeout=5)
    assert cmd.command == "stop" and cmd.job_id is None

    r = httpx.post(srv.url + "/ui/api/cancel", headers=h, json={"job_id": "job-7"}, timeout=10)
    assert r.status_code == 200
    cmd = cell.controls.get(timeout=5)
    assert cmd.command == "cancel" and cmd.job_id == "job-7"


def planned_seq(srv, h) -> int:
    return httpx.get(srv.url + "/ui/api/last", headers=h, timeout=10).json()["frame_seq"]


def test_execute_publishes_the_top_grasp_of_the_planned_frame(cell_server):
    srv, cell, h = cell_server, cell_server.cell, cell_server.headers
    planned = httpx.post(srv.url + "/ui/api/plan", headers=h, timeout=30).json()["answer"]
    assert httpx.post(srv.url + "/ui/api/execute", headers=h, json={}, timeout=10).status_code == 422
    # a newer frame (another scene) shown since the plan: execute still ranks the planned frame
    original = cell.frame
    cell.frame = scene_frame(box=(80, 300, 200, 420))
    time.sleep(1.2)
    shown = httpx.get(srv.url + "/ui/api/frame", headers=h, timeout=20).json()
    cell.frame = original
    assert shown["seq"] > planned_seq(srv, h)
    res = None
    for _ in range(20):  # the plan publisher's peer may need a moment to link
        res = httpx.post(srv.url + "/ui/api/execute", headers=h, json={"confirm": True}, timeout=30).json()
        try:
            plan = json.loads(cell.plans.get(timeout=1.0))
            break
        except queue.Empty:
            continue
    else:
        pytest.fail("no plan reached the cell")
    assert plan["job_id"] == res["answer"]["job_id"]
    assert plan["grasp"]["x"] == pytest.approx(planned["grasps"][0]["world"]["x"])
    assert plan["grasp"]["y"] == pytest.approx(planned["grasps"][0]["world"]["y"])
    assert res["frame"]["seq"] < shown["seq"] and res["answer"]["grasps"][0] == {
        **planned["grasps"][0]}


def test_events_relay_zenoh_status_puts_as_sse(cell_server):
    srv, cell = cell_server, cell_server.cell
    got: list[dict] = []
    opened = threading.Event()

    def read():
        with httpx.stream("GET", srv.url + "/ui/api/events", headers=srv.headers, timeout=30) as r:
            assert r.headers["content-type"].startswith("text/event-stream")
            opened.set()
            for line in r.iter_lines():
                if line.startswith("data:"):
                    got.append(json.loads(line[5:]))
                    if got[-1]["final"]:
                        return

    t = threading.Thread(target=read, daemon=True)
    t.start()
    assert opened.wait(10)
    job = f"sse-{int(time.time() * 1000)}"
    deadline = time.time() + 10
    while not got and time.time() < deadline:  # the subscription may need a moment to reach the peer
        cell.put_status(StatusEvent(job_id=job, seq=0, state="accepted", executor_id="ex0"))
        time.sleep(0.3)
    assert got, "no status event relayed"
    for seq, st in enumerate(["moving", "closing", "lifting"], start=1):
        cell.put_status(StatusEvent(job_id=job, seq=seq, state=st, executor_id="ex0"))
    cell.put_status(StatusEvent(job_id=job, seq=4, state="failed", reason="object slipped", executor_id="ex0"))
    t.join(10)
    assert not t.is_alive()
    mine = [e for e in got if e["job_id"] == job]
    seqs = sorted({e["seq"] for e in mine})
    assert seqs == [0, 1, 2, 3, 4]
    assert mine[-1]["state"] == "failed" and mine[-1]["reason"] == "object slipped" and mine[-1]["final"]
    last = httpx.get(srv.url + "/ui/api/last", headers=srv.headers, timeout=10).json()
    assert [e["seq"] for e in last["events"] if e["job_id"] == job][-1] == 4

    # a stream ends after max_s; the next one, with after=<an id>, replays what came since, once each
    ids = [e["event_id"] for e in mine]
    assert ids == sorted(ids)
    first = min(e["event_id"] for e in mine if e["seq"] == 1)
    t0 = time.monotonic()
    replayed, ids_seen = [], []
    with httpx.stream("GET", srv.url + "/ui/api/events", params={"after": first, "max_s": 1},
                      headers=srv.headers, timeout=30) as r:
        for line in r.iter_lines():
            if line.startswith("id:"):
                ids_seen.append(int(line[3:]))
            if line.startswith("data:"):
                replayed.append(json.loads(line[5:]))
    assert time.monotonic() - t0 < 5  # the stream ended by itself
    assert [e["seq"] for e in replayed if e["job_id"] == job] == [2, 3, 4] and ids_seen == sorted(set(ids_seen))


def test_execute_and_stop_need_the_execute_scope(make_server):
    from fsg_inference.settings import Settings

    if "api_keys" not in Settings.model_fields:
        pytest.skip("this service has no scoped API keys (FSG_API_KEYS)")
    import hashlib

    entries = [{"name": n, "sha256": hashlib.sha256(k.encode()).hexdigest(), "scopes": s}
               for n, k, s in (("reader", "read-key", ["read"]), ("operator", "exec-key", ["execute"]))]
    port = free_port()
    with fake_cell(port) as cell:
        srv = make_server(execute_enabled=True, cell=CELL, zenoh_connect=[f"tcp/127.0.0.1:{port}"],
                          api_keys=json.dumps(entries))
        try:
            read, op = {"X-API-Key": "read-key"}, {"X-API-Key": "exec-key"}
            assert httpx.get(srv.url + "/ui", timeout=10).status_code == 200
            assert httpx.get(srv.url + "/ui/api/state", headers=read, timeout=10).status_code == 200
            for path in ("/ui/api/stop", "/ui/api/execute"):
                r = httpx.post(srv.url + path, headers=read, json={"confirm": True}, timeout=10)
                assert r.status_code == 403 and r.json()["error"]["code"] == "forbidden", r.text
            assert cell.controls.empty()
            assert httpx.post(srv.url + "/ui/api/stop", headers=op, json={"confirm": True}, timeout=10).status_code == 200
            assert cell.controls.get(timeout=5).command == "stop"
        finally:
            srv.stop()
