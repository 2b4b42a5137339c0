"""Operations: liveness, readiness, metrics, concurrency (queueing, 503 when the queue is full)."""

from __future__ import annotations

import json
import shutil
import socket
import threading
import time

import httpx
import pytest

from .helpers import files_for, metric


def test_healthz_and_readyz(client):
    assert client.get("/healthz").json() == {"status": "ok"}
    r = client.get("/readyz")
    assert r.status_code == 200
    body = r.json()
    assert body["ready"] is True and body["models_loaded"] is True
    assert all(m["warm"] for m in body["models"].values()) and set(body["models"]) == {
        "fsg", "ggcnn2-rgbd", "ggcnn2-depth"}


def test_metrics_change_after_requests(client, scene):
    before = client.get("/metrics").text
    for _ in range(2):
        assert client.post("/grasp", files=files_for(scene["rgb_png"], scene["depth_png"], scene["camera"])
                           ).status_code == 200
    assert client.post("/grasp", params={"top_k": 0}, files=files_for(scene["rgb_png"], scene["depth_png"],
                                                                       scene["camera"])).status_code == 422
    after = client.get("/metrics").text
    ok = "fsg_http_requests_total"
    assert metric(after, ok, route="/grasp", method="POST", status="200") == metric(
        before, ok, route="/grasp", method="POST", status="200") + 2
    assert metric(after, ok, route="/grasp", status="422") >= metric(before, ok, route="/grasp", status="422") + 1
    for stage in ("decode", "preprocess", "inference", "postprocess", "total"):
        assert metric(after, "fsg_grasp_stage_seconds_count", stage=stage) == metric(
            before, "fsg_grasp_stage_seconds_count", stage=stage) + 2
    assert metric(after, "fsg_model_inference_seconds_count", model="fsg") == metric(
        before, "fsg_model_inference_seconds_count", model="fsg") + 2
    assert metric(after, "fsg_model_inference_seconds_sum", model="fsg") > metric(
        before, "fsg_model_inference_seconds_sum", model="fsg")
    assert "fsg_http_requests_in_flight" in after
    assert metric(after, "fsg_models_ready") == 1.0


def test_readiness_turns_true_after_warmup(make_server, scene):
    srv = make_server(wait_ready=False, models=["ggcnn2-depth"], warmup_runs=60)
    r = httpx.get(srv.url + "/readyz", timeout=10)
    assert r.status_code == 503 and r.json()["ready"] is False
    assert httpx.get(srv.url + "/healthz", timeout=10).status_code == 200  # live while loading
    g = httpx.post(srv.url + "/grasp", params={"model": "ggcnn2-depth"}, timeout=30,
                   files=files_for(scene["rgb_png"], scene["depth_png"], scene["camera"]))
    if g.status_code == 503:  # still warming up
        assert g.json()["error"]["code"] == "not_ready" and "retry-after" in g.headers
    t0 = time.time()
    while httpx.get(srv.url + "/readyz", timeout=10).status_code != 200:
        assert time.time() - t0 < 120
        time.sleep(0.05)
    body = httpx.get(srv.url + "/readyz", timeout=10).json()
    assert body["ready"] and body["models"]["ggcnn2-depth"]["warm"]
    srv.stop()


def test_model_with_wrong_sha256_is_not_ready(make_server, models_dir, tmp_path):
    shutil.copy(models_dir / "ggcnn2-depth.onnx", tmp_path / "ggcnn2-depth.onnx")
    card = json.loads((models_dir / "ggcnn2-depth.json").read_text())
    card["onnx_sha256"] = "0" * 64
    (tmp_path / "ggcnn2-depth.json").write_text(json.dumps(card))
    srv = make_server(wait_ready=False, models_dir=tmp_path)
    t0 = time.time()
    while not (body := httpx.get(srv.url + "/readyz", timeout=10).json())["models_loaded"]:
        assert time.time() - t0 < 60
        time.sleep(0.05)
    assert body["ready"] is False and "sha256" in body["model_errors"]["ggcnn2-depth"]
    srv.stop()


def _concurrent(url: str, files: dict, n: int):
    codes: list[int] = [0] * n

    def one(i):
        codes[i] = httpx.post(url + "/grasp", files=files, timeout=120).status_code

    ts = [threading.Thread(target=one, args=(i,)) for i in range(n)]
    for t in ts:
        t.start()
    return codes, ts


def test_concurrent_requests_queue_and_loop_stays_free(make_server, scene):
    srv = make_server(workers=1, queue_size=8)
    files = files_for(scene["rgb_png"], scene["depth_png"], scene["camera"])
    codes, ts = _concurrent(srv.url, files, 6)
    seen_depth, health_ms = 0.0, []
    while any(t.is_alive() for t in ts):
        t0 = time.perf_counter()
        m = httpx.get(srv.url + "/metrics", timeout=10).text  # served by the event loop during inference
        health_ms.append((time.perf_counter() - t0) * 1e3)
        seen_depth = max(seen_depth, metric(m, "fsg_grasp_queue_depth"))
        time.sleep(0.01)
    for t in ts:
        t.join()
    assert codes == [200] * 6
    assert seen_depth >= 2  # requests were waiting in the queue while /metrics answered
    srv.stop()


def test_full_queue_answers_503_with_retry_after(make_server, scene):
    """workers=1, queue_size=0: a request waiting for the (blocked) worker holds the only slot; the
    next one gets 503. (Issue 16: a slot is taken only once the body is read, so the request that
    holds it here is a whole one, not a slow upload as before.)"""
    srv = make_server(workers=1, queue_size=0)
    st = srv.app.state.fsg
    gate = threading.Event()
    st.pool.submit(gate.wait, 30)  # the only worker is busy
    files = files_for(scene["rgb_png"], scene["depth_png"], scene["camera"])
    first: list = []
    t = threading.Thread(target=lambda: first.append(httpx.post(srv.url + "/grasp", files=files, timeout=60)))
    t.start()
    try:
        t0 = time.time()
        while metric(httpx.get(srv.url + "/metrics", timeout=10).text, "fsg_grasp_queue_depth") < 1:
            assert time.time() - t0 < 10
            time.sleep(0.01)
        r = httpx.post(srv.url + "/grasp", files=files, timeout=30)
        assert r.status_code == 503, r.text
        assert r.json()["error"]["code"] == "overloaded" and int(r.headers["retry-after"]) >= 1
        assert metric(httpx.get(srv.url + "/metrics", timeout=10).text, "fsg_grasp_rejected_total") == 1
    finally:
        gate.set()
        t.join()
    assert first[0].status_code == 200  # the slot's holder is served once the worker is free
    assert httpx.post(srv.url + "/grasp", files=files, timeout=30).status_code == 200
    srv.stop()


def _slow_upload(url: str) -> socket.socket:
    """A client that sends the headers and the first bytes of a 100 kB body, then nothing."""
    host, port = url.removeprefix("http://").split(":")
    s = socket.create_connection((host, int(port)), timeout=10)
    s.sendall(b"POST /grasp HTTP/1.1\r\nHost: x\r\nContent-Type: multipart/form-data; boundary=b\r\n"
              b"Content-Length: 100000\r\n\r\n--b\r\n")
    return s


def test_slow_uploads_hold_no_slot_and_time_out_with_408(make_server, scene):
    srv = make_server(workers=1, queue_size=0, body_timeout_s=2.0)
    files = files_for(scene["rgb_png"], scene["depth_png"], scene["camera"])
    slow = [_slow_upload(srv.url) for _ in range(3)]
    try:
        time.sleep(0.3)
        t0 = time.time()
        r = httpx.post(srv.url + "/grasp", files=files, timeout=30)  # served while three uploads dawdle
        assert r.status_code == 200, r.text
        assert time.time() - t0 < 1.9
        for s in slow:
            s.settimeout(10)
            head = s.recv(4096).decode("latin-1")
            assert head.startswith("HTTP/1.1 408"), head
            assert '"field":"body"' in head.replace(" ", "") and "2 s" in head
    finally:
        for s in slow:
            s.close()
    srv.stop()


@pytest.mark.parametrize("path", ["/nope", "/v1/models/x"])
def test_unknown_route_is_error_json(client, path):
    r = client.get(path)
    assert r.status_code == 404 and r.json()["error"]["code"] == "not_found"
