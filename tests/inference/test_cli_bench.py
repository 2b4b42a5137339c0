"""`fsg serve` as a real process, and a small `fsg bench serve` run (figures and JSON)."""

from __future__ import annotations

import json
import os
import subprocess
import sys

import httpx
from fsg.net import free_port, wait_http

from .helpers import files_for


def test_fsg_serve_process(models_dir, scene):
    port = free_port()
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    proc = subprocess.Popen([sys.executable, "-m", "fsg.cli", "serve", "--host", "127.0.0.1", "--port", str(port),
                             "--models", str(models_dir), "--model", "ggcnn2-depth", "--threads", "1",
                             "--no-execute"], env=env, stderr=subprocess.PIPE, text=True)
    url = f"http://127.0.0.1:{port}"
    try:
        wait_http(url + "/readyz", 60, proc=proc)  # fails the test if fsg serve exits or never gets ready
        assert [m["name"] for m in httpx.get(url + "/v1/models").json()["models"]] == ["ggcnn2-depth"]
        r = httpx.post(url + "/grasp", params={"model": "ggcnn2-depth"}, timeout=30,
                       files=files_for(scene["rgb_png"], scene["depth_png"], scene["camera"]))
        assert r.status_code == 200, r.text
        rid = r.json()["request_id"]
    finally:
        proc.terminate()
        _, err = proc.communicate(timeout=20)
    # structured JSON logs on stderr, one object per line, with the request id
    lines = [json.loads(ln) for ln in err.splitlines() if ln.startswith("{")]
    access = [ln for ln in lines if ln.get("request_id") == rid and ln.get("path") == "/grasp"]
    assert access and access[0]["status"] == 200 and access[0]["duration_ms"] > 0


def test_bench_serve_small(models_dir, tmp_path):
    from fsg_tools.bench import serve_bench as bench

    out = tmp_path / "serve.json"
    res = bench.run(models_dir, "ggcnn2-depth", requests=6, seed=1, concurrencies=(1, 2), threads=1,
                    json_path=str(out), show=False)
    saved = json.loads(out.read_text())
    assert saved["model"] == "ggcnn2-depth" and saved["random_weights"] is False
    assert saved["bare_session_ms"]["p50"] > 0 and saved["bare_session_ms"]["n"] >= 40
    assert [lv["concurrency"] for lv in saved["levels"]] == [1, 2]
    for lv in saved["levels"]:
        assert lv["n"] == 6 and not lv["errors"]
        assert lv["p50"] <= lv["p95"] <= lv["p99"]
        assert lv["p50"] >= lv["server_stage_p50_ms"]["inference"]
    assert saved["p50_c1_over_bare"] == res["p50_c1_over_bare"] > 0
    # the bare CPU fp32 session always, OpenVINO bf16 where it starts, and the service's own runtime
    from fsg.ort_session import make_session

    ov = make_session(models_dir / "ggcnn2-depth.onnx", "openvino", "bf16", 1)
    assert set(saved["bare_sessions_ms"]) == {"cpu-fp32", f"{ov.provider}-{ov.precision}",
                                              f"{saved['provider']}-{saved['precision']}"}
    assert saved["bare_session_ms"] == saved["bare_sessions_ms"][f"{saved['provider']}-{saved['precision']}"]
    assert set(saved["targets"]) == set(bench.TARGETS)
    assert saved["targets"]["c1_p50_over_bare_cpu_fp32"]["value"] > 0
    assert saved["targets"]["c4_requests_per_s"]["value"] is None  # concurrency 4 was not run
    table = bench.format_table(res)
    assert "bare onnxruntime session cpu-fp32" in table and "p50 at concurrency 1" in table
