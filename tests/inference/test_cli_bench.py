"""`fsg serve` as a real process, and a small `fsg bench serve` run (figures and JSON)."""

from __future__ import annotations

import json
import os
import subprocess
import sys

import httpx
import numpy as np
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
    for lv in saved["levels"]:  # each level beside each bare session
        assert set(lv["p50_over_bare"]) == set(saved["bare_sessions_ms"])
        assert lv["p50_over_bare"]["cpu-fp32"] == lv["p50"] / saved["bare_sessions_ms"]["cpu-fp32"]["p50"]
    assert all(b["requests_per_s"] > 0 for b in saved["bare_sessions_ms"].values())
    for lv in saved["levels"]:  # the service's process tree and the client, CPU ms per request
        assert lv["server_cpu_ms_per_request"] > 0 and lv["client_cpu_ms_per_request"] > 0
    assert saved["intra_op_threads"] == 1 and saved["server_processes"] == 1
    assert saved["server"] == "fsg serve"  # what ships: its uvicorn options and guarded protocol
    assert saved["upload"] == "png" and saved["frame"].endswith("PNG rgb + 16-bit PNG depth")  # the default
    table = bench.format_table(res)
    assert "bare session cpu-fp32" in table and "x cpu-fp32" in table and "p50 at concurrency 1" in table
    assert table.count("POST /grasp, concurrency") == 2


def test_bench_serve_two_processes_on_dataset_frames(models_dir, tmp_path):
    """--processes 2 (uvicorn worker processes) answering frames of a dataset directory in turn."""
    from fsg_tools.bench import serve_bench as bench

    from .helpers import D435, T_WORLD_CAMERA, box_scene

    scenes = [box_scene(seed=i, box=(250 + 30 * i, 200, 320 + 30 * i, 260)) for i in range(3)]
    np.savez(tmp_path / "shard_00000.npz", rgb=np.stack([r for r, _ in scenes]),
             depth=np.stack([d for _, d in scenes]),
             intrinsics=np.array([[D435["fx"], D435["fy"], D435["cx"], D435["cy"]]] * 3),
             T_world_camera=np.array([T_WORLD_CAMERA] * 3, float))
    assert len(bench.dataset_frames(tmp_path, 2)) == 2 and len(bench.dataset_frames(tmp_path, 10)) == 3
    res = bench.run(models_dir, "ggcnn2-depth", requests=6, seed=1, concurrencies=(2,), threads=1, workers=1,
                    processes=2, data=tmp_path, frames=3, show=False)
    (lv,) = res["levels"]
    assert lv["n"] == 6 and not lv["errors"] and res["server_processes"] == 2
    assert res["server"] == "uvicorn --workers 2 (no head guard)"
    assert lv["server_cpu_ms_per_request"] > 0  # both worker processes counted (the whole process tree)
    assert res["frame"].startswith(f"3 scenes of {tmp_path} (640x480")


def test_bench_serve_npy_upload(models_dir, tmp_path):
    """--upload npy: the clients send .npy uint8 rgb + .npy uint16 depth, the same pixels as the PNGs;
    the run records it."""
    from fsg_inference.decode import decode_depth, decode_rgb
    from fsg_tools.bench import serve_bench as bench

    rgb, depth = bench.synthetic_frame(3)
    png, npy = bench.encode_request(rgb, depth), bench.encode_request(rgb, depth, upload="npy")
    assert (png["rgb"][0], png["depth"][0], npy["rgb"][0], npy["depth"][0]) == ("rgb.png", "depth.png", "rgb.npy",
                                                                                 "depth.npy")
    for part, dec in (("rgb", lambda b: decode_rgb(b, 1 << 24)), ("depth", lambda b: decode_depth(b, 0.001, 1 << 24))):
        assert dec(npy[part][1]).tobytes() == dec(png[part][1]).tobytes()
    out = tmp_path / "serve.json"
    res = bench.run(models_dir, "ggcnn2-rgbd", requests=4, seed=1, concurrencies=(1,), threads=1,
                    json_path=str(out), show=False, upload="npy")
    saved = json.loads(out.read_text())
    assert saved["upload"] == "npy" and ".npy uint16 depth" in saved["frame"]
    assert saved["upload_bytes_per_request"] > 640 * 480 * 5  # uncompressed: 3 + 2 bytes a pixel
    (lv,) = saved["levels"]
    assert lv["n"] == 4 and not lv["errors"]
    assert "upload npy" in bench.format_table(res)


def test_bench_serve_cli_upload_flag(capsys):
    from fsg.cli import main

    assert main(["bench", "serve", "--transport", "zenoh", "--upload", "npy"]) == 2
    assert "--upload" in capsys.readouterr().err
