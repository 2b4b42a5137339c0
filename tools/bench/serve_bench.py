"""`fsg bench serve`: latency and throughput of POST /grasp over loopback at concurrency 1, 2, 4, 8, next
to bare onnxruntime sessions of the same model measured in the same run: the CPU provider in fp32,
OpenVINO in bf16 (where it starts) and the runtime the service runs on.

The service runs in its own process (`fsg serve` on a free loopback port, as in production) with the
given provider / precision / intra-op threads / workers (threads of the request pool) / processes
(uvicorn worker processes, each with its own models, queue and stream state); the client uses one
keep-alive httpx connection per concurrent caller, in this process (its CPU time is the machine's
too). Frames: a synthetic 640 x 480 box-on-table scene (seeded), or with `data` the first
`frames` scenes of a dataset directory (`fsg data generate`'s shards: rendered RGB-D, their
intrinsics and camera pose, no table plane, so the service fits one per request), sent in turn in
the `upload` formats (`UPLOADS`: `png`, PNG RGB + 16-bit PNG depth, the default; `npy`, uncompressed
.npy uint8 RGB + .npy uint16 depth in mm, the same pixels). Without models/<model>.onnx a random-weight model is exported (needs
torch) and the result says so. Times in milliseconds. Targets (`TARGETS`): p50 at concurrency 1
<= 0.6 x the bare CPU fp32 session and <= 1.5 x the bare OpenVINO bf16 session; >= 60 requests/s
at concurrency 4 with p99 <= 3 x its p50.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

import numpy as np
from fsg.grasp_client import depth_to_z16, npy_bytes
from fsg.net import free_port, wait_http
from fsg.ort_session import add_runtime_args

TARGETS = {"c1_p50_over_bare_cpu_fp32": 0.6, "c1_p50_over_bare_openvino_bf16": 1.5, "c4_requests_per_s": 60.0,
           "c4_p99_over_p50": 3.0}
BARE = (("cpu", "fp32"), ("openvino", "bf16"))


def synthetic_frame(seed: int = 0, h: int = 480, w: int = 640):
    """A box 50 mm high on a table 1.0 m below a D435-like camera; 1 % depth dropouts."""
    rng = np.random.default_rng(seed)
    depth = np.full((h, w), 1.0, np.float32) + rng.normal(0, 0.001, (h, w)).astype(np.float32)
    bx, by = int(rng.integers(250, 330)), int(rng.integers(170, 250))
    depth[by:by + 60, bx:bx + 60] = 0.95
    depth[rng.random((h, w)) < 0.01] = 0
    rgb = np.full((h, w, 3), (150, 140, 120), np.uint8)
    rgb[by:by + 60, bx:bx + 60] = (200, 40, 40)
    return rgb, depth


def multipart_body(files: dict, boundary: str = "fsgbenchboundary7d3c") -> tuple[bytes, str]:
    """The multipart/form-data body of `files` (built once, so the client adds no encoding time)."""
    out = bytearray()
    for name, (fname, data, ctype) in files.items():
        data = data.encode() if isinstance(data, str) else data
        out += (f"--{boundary}\r\nContent-Disposition: form-data; name=\"{name}\"; filename=\"{fname}\"\r\n"
                f"Content-Type: {ctype}\r\n\r\n").encode()
        out += data + b"\r\n"
    out += f"--{boundary}--\r\n".encode()
    return bytes(out), f"multipart/form-data; boundary={boundary}"


D435_CAMERA = {"fx": 609.7, "fy": 608.6, "cx": 324.0, "cy": 227.5, "depth_scale": 0.001}
UPLOADS = {"png": "PNG rgb + 16-bit PNG depth", "npy": ".npy uint8 rgb + .npy uint16 depth (mm)"}


def encode_request(rgb: np.ndarray, depth: np.ndarray, camera: dict | None = None, upload: str = "png") -> dict:
    """The multipart parts of one frame (depth in metres, sent as uint16 in units of the camera's
    depth_scale, 1 mm by default: fsg.grasp_client.depth_to_z16) in the `upload` formats of UPLOADS;
    both carry the same pixels."""
    import cv2

    cam = camera or D435_CAMERA
    z16 = depth_to_z16(depth, float(cam.get("depth_scale", 0.001)))
    camera_part = ("camera.json", json.dumps(cam), "application/json")
    if upload == "npy":
        return {"rgb": ("rgb.npy", npy_bytes(np.ascontiguousarray(rgb, np.uint8)), "application/octet-stream"),
                "depth": ("depth.npy", npy_bytes(z16), "application/octet-stream"), "camera": camera_part}
    if upload != "png":
        raise ValueError(f"upload must be one of {sorted(UPLOADS)}, got {upload!r}")
    rgb_png = cv2.imencode(".png", np.ascontiguousarray(rgb[..., ::-1]), [cv2.IMWRITE_PNG_COMPRESSION, 1])[1]
    depth_png = cv2.imencode(".png", z16, [cv2.IMWRITE_PNG_COMPRESSION, 1])[1]
    return {"rgb": ("rgb.png", rgb_png.tobytes(), "image/png"),
            "depth": ("depth.png", depth_png.tobytes(), "image/png"), "camera": camera_part}


def dataset_frames(path: str | Path, n: int) -> list[tuple[np.ndarray, np.ndarray, dict]]:
    """The first `n` scenes (rgb, depth m, camera JSON with intrinsics and pose) of a dataset directory."""
    shards = sorted(p for p in Path(path).glob("shard_*.npz") if not p.name.endswith(".tmp.npz"))
    if not shards:
        raise SystemExit(f"fsg bench serve: {path} holds no shard_*.npz (a directory of fsg data generate)")
    out = []
    for shard in shards:
        with np.load(shard) as z:
            for i in range(len(z["depth"])):
                fx, fy, cx, cy = (float(v) for v in z["intrinsics"][i])
                cam = {"fx": fx, "fy": fy, "cx": cx, "cy": cy, "depth_scale": 0.001,
                       "T_world_camera": np.asarray(z["T_world_camera"][i], float).tolist()}
                out.append((z["rgb"][i], z["depth"][i], cam))
                if len(out) == n:
                    return out
    return out


def ensure_model(models_dir: Path, model: str, seed: int) -> tuple[Path, bool]:
    """(models dir holding <model>.onnx + card, random weights?)."""
    if (models_dir / f"{model}.onnx").exists() and (models_dir / f"{model}.json").exists():
        return models_dir, False
    from fsg.digest import sha256_file
    from fsg.model.export import export_random_model
    from fsg.train.cards import base_card, write_card

    d = Path(tempfile.mkdtemp(prefix="fsg-bench-models-"))
    export_random_model(model, d / f"{model}.onnx", seed=seed)
    card = base_card(model, "random-bench")
    card["onnx_sha256"] = sha256_file(d / f"{model}.onnx")
    write_card(card, d / f"{model}.json")
    return d, True


def bare_session_ms(model_path: Path, card: dict, rgb, depth, threads: int, repeats: int, provider: str = "cpu",
                    precision: str = "fp32") -> tuple[list[float], str]:
    """Times (ms) of a bare onnxruntime session on this frame's real network input, and what it ran on."""
    from fsg.ort_session import make_session
    from fsg.preprocess import preprocess_frame

    sess, prov, prec = make_session(model_path, provider, precision, threads)
    pre = preprocess_frame(rgb, depth, None, spec=card.get("input"))
    x = np.ascontiguousarray(pre.net_input[None], np.float32)
    names = [o.name for o in sess.get_outputs()]
    for _ in range(3):
        sess.run(names, {"input": x})
    out = []
    for _ in range(repeats):
        t = time.perf_counter()
        sess.run(names, {"input": x})
        out.append((time.perf_counter() - t) * 1e3)
    return out, f"{prov}-{prec}"


def _pct(a: list[float]) -> dict:
    v = np.asarray(a, float)
    return {"p50": float(np.percentile(v, 50)), "p95": float(np.percentile(v, 95)),
            "p99": float(np.percentile(v, 99)), "mean": float(v.mean()), "n": int(v.size)}


def tree_cpu_s(pid: int) -> float | None:
    """User + system CPU seconds of process `pid` and all its descendants (Linux /proc), else None."""
    tick = os.sysconf("SC_CLK_TCK") if hasattr(os, "sysconf") else 100
    total, todo, seen = 0.0, [pid], set()
    try:
        while todo:
            p = todo.pop()
            if p in seen:
                continue
            seen.add(p)
            stat = Path(f"/proc/{p}/stat").read_text()
            fields = stat[stat.rindex(")") + 2:].split()
            total += (int(fields[11]) + int(fields[12])) / tick  # utime, stime
            for task in Path(f"/proc/{p}/task").iterdir():
                todo += [int(c) for c in (task / "children").read_text().split()]
    except (OSError, ValueError):
        return None
    return total


def run_level(url: str, files: dict | list[dict], params: dict, concurrency: int, requests: int,
              server_pid: int | None = None) -> dict:
    """`requests` POST /grasp split over `concurrency` callers, each sending the frames of `files`
    in turn (one dict of parts, or a list of them); client-side latency (ms). CPU per request (ms):
    the server's process tree (`server_pid`, Linux) and this client's, which share the machine;
    unlike latency they hardly change with the machine's load."""
    import httpx

    bodies = [multipart_body(f) for f in (files if isinstance(files, list) else [files])]
    headers = {"content-type": bodies[0][1]}  # one boundary for all
    lat: list[float] = []
    server_t: list[dict] = []
    errors: dict[str, int] = {}
    lock = threading.Lock()
    per = [requests // concurrency + (1 if i < requests % concurrency else 0) for i in range(concurrency)]

    def caller(n: int, first: int):
        with httpx.Client(base_url=url, timeout=120) as c:
            c.post("/grasp", content=bodies[0][0], headers=headers, params=params)  # connect + warm this connection
            for j in range(n):
                body = bodies[(first + j) % len(bodies)][0]
                t = time.perf_counter()
                r = c.post("/grasp", content=body, headers=headers, params=params)
                dt = (time.perf_counter() - t) * 1e3
                with lock:
                    if r.status_code == 200:
                        lat.append(dt)
                        server_t.append(r.json()["timings_ms"])
                    else:
                        errors[str(r.status_code)] = errors.get(str(r.status_code), 0) + 1

    cpu0 = (tree_cpu_s(server_pid) if server_pid else None, time.process_time())
    t0 = time.perf_counter()
    ts = [threading.Thread(target=caller, args=(n, i)) for i, n in enumerate(per) if n > 0]
    for t in ts:
        t.start()
    for t in ts:
        t.join()
    wall = time.perf_counter() - t0
    server_cpu = tree_cpu_s(server_pid) if server_pid else None
    calls = requests + len(ts)  # each caller's warm-up request too
    cpu = {"server_cpu_ms_per_request": None if server_cpu is None or cpu0[0] is None
           else (server_cpu - cpu0[0]) * 1e3 / calls,
           "client_cpu_ms_per_request": (time.process_time() - cpu0[1]) * 1e3 / calls}
    stages = {k: float(np.median([s[k] for s in server_t])) for k in server_t[0]} if server_t else {}
    return {"concurrency": concurrency, **(_pct(lat) if lat else {"n": 0}), "throughput_rps": len(lat) / wall, **cpu,
            "errors": errors, "server_stage_p50_ms": stages}


def served_model(url: str, model: str, timeout: float = 120.0) -> dict:
    """The service's /v1/models entry of `model`, polled until it is listed: with several uvicorn
    worker processes /readyz may answer from one that has its model while another still loads."""
    import httpx

    deadline = time.monotonic() + timeout
    while True:
        listed = httpx.get(url + "/v1/models", timeout=10).json()["models"]
        found = next((m for m in listed if m["name"] == model), None)
        if found is not None:
            return found
        if time.monotonic() > deadline:
            raise RuntimeError(f"model {model!r} not served at {url} after {timeout:.0f} s "
                               f"(listed: {[m['name'] for m in listed]})")
        time.sleep(0.2)


class ServiceProcess:
    """The service in a child process on a free loopback port: `fsg serve` (what ships: its uvicorn
    options, the guarded HTTP protocol of fsg_inference.serving), or with several `processes`
    `uvicorn --factory fsg_inference.app:create_app --workers N` (fsg serve runs one process; uvicorn's
    CLI takes no protocol class, so those run its default protocol without the head guard)."""

    def __init__(self, models_dir: Path, model: str, threads: int | None, workers: int | None, queue: int,
                 provider: str = "auto", precision: str = "auto", processes: int = 1,
                 extra_env: dict[str, str] | None = None):
        self.port = free_port()
        self.url = f"http://127.0.0.1:{self.port}"
        env = {**os.environ, "FSG_MODELS_DIR": str(models_dir), "FSG_MODELS": model, "FSG_QUEUE_SIZE": str(queue),
               "FSG_PROVIDER": provider, "FSG_PRECISION": precision,
               "FSG_EXECUTE_ENABLED": "false", "FSG_LOG_LEVEL": "WARNING", "FSG_DEFAULT_MODEL": model,
               **(extra_env or {})}
        for key, v in (("FSG_INTRA_OP_THREADS", threads), ("FSG_WORKERS", workers)):  # None: the service's default
            if v is not None:
                env[key] = str(v)
        self.server = "fsg serve" if processes == 1 else f"uvicorn --workers {processes} (no head guard)"
        self.proc = subprocess.Popen(self.command(processes), env=env)

    def command(self, processes: int) -> list[str]:
        """fsg serve for one process, uvicorn's CLI for several (see the class docstring)."""
        if processes == 1:
            return [sys.executable, "-m", "fsg.cli", "serve", "--host", "127.0.0.1", "--port", str(self.port)]
        return [sys.executable, "-m", "uvicorn", "--factory", "fsg_inference.app:create_app", "--host", "127.0.0.1",
                "--port", str(self.port), "--log-level", "warning", "--no-access-log", "--workers", str(processes)]

    def wait_ready(self, timeout: float = 120) -> None:
        wait_http(self.url + "/readyz", timeout, proc=self.proc)

    def close(self) -> None:
        self.proc.terminate()
        try:
            self.proc.wait(timeout=15)
        except subprocess.TimeoutExpired:
            self.proc.kill()


def run(models_dir: str | Path = "models", model: str = "fsg", requests: int = 200, seed: int = 0,
        concurrencies=(1, 2, 4, 8), threads: int | None = None, workers: int | None = None, url: str | None = None,
        json_path: str | None = None, show: bool = True, provider: str = "auto", precision: str = "auto",
        processes: int = 1, data: str | Path | None = None, frames: int = 10, upload: str = "png") -> dict:
    """threads / workers None: the service's defaults (fsg_inference.settings, FSG_* of this environment);
    upload: the formats the clients send (UPLOADS)."""
    import logging

    from fsg_inference.settings import Settings
    from tqdm import tqdm

    defaults = Settings(execute_enabled=False)
    threads = defaults.intra_op_threads if threads is None else threads
    workers = defaults.workers if workers is None else workers

    logging.getLogger("httpx").setLevel(logging.WARNING)  # no log line per request in the measured loop
    mdir, random_weights = ensure_model(Path(models_dir), model, seed)
    card = json.loads((mdir / f"{model}.json").read_text())
    scenes = dataset_frames(data, frames) if data else [(*synthetic_frame(seed), None)]
    rgb, depth = scenes[0][:2]  # the bare sessions' input
    files = [encode_request(r, d, cam, upload) for r, d, cam in scenes]
    params = {"model": model, "top_k": 5}
    svc = None
    if url is None:
        svc = ServiceProcess(mdir, model, threads, workers, max(concurrencies) * 2, provider, precision, processes)
        url = svc.url
    onnx, n_bare = mdir / f"{model}.onnx", max(20, requests // 4)
    bare: dict[str, list[float]] = {}

    def time_bare(runtimes):  # before and after the levels: the machine's load drifts
        for prov, prec in runtimes:
            times, ran = bare_session_ms(onnx, card, rgb, depth, threads, n_bare, prov, prec)
            bare.setdefault(ran, []).extend(times)

    try:
        if svc:
            svc.wait_ready()
        served = served_model(url, model)
        runtimes = list(dict.fromkeys([*BARE, (served["provider"], served["precision"])]))
        time_bare(runtimes)
        levels = []
        for c in tqdm(concurrencies, desc="concurrency", disable=not show):
            levels.append(run_level(url, files, params, c, requests, svc.proc.pid if svc else None))
        time_bare(runtimes)
    finally:
        if svc:
            svc.close()
    bare_stats = {k: {**_pct(v), "requests_per_s": 1000.0 / float(np.mean(v))} for k, v in bare.items()}
    service_rt = f"{served['provider']}-{served['precision']}"
    for lv in levels:  # each level's p50 beside each bare session's
        lv["p50_over_bare"] = {k: lv["p50"] / b["p50"] for k, b in bare_stats.items()} if lv["n"] else {}
    frame = (f"{len(scenes)} scenes of {data} ({scenes[0][1].shape[1]}x{scenes[0][1].shape[0]}, poses, no table plane)"
             if data else "640x480 synthetic box scene") + f", {UPLOADS[upload]}"
    result = {
        "benchmark": "serve", "model": model, "random_weights": random_weights, "requests_per_level": requests,
        "seed": seed, "intra_op_threads": threads, "server_workers": workers, "server_processes": processes,
        "openvino_streams": defaults.openvino_streams, "cpu_count": os.cpu_count(),
        "load_average": list(os.getloadavg()) if hasattr(os, "getloadavg") else None,
        "provider": served["provider"], "precision": served["precision"],
        "server": svc.server if svc else f"external ({url})", "frame": frame, "upload": upload, "upload_bytes_per_request": round(float(np.mean(
            [sum(len(p[1]) for p in f.values()) for f in files]))), "url": url,
        "bare_sessions_ms": bare_stats, "bare_session_ms": bare_stats[service_rt], "levels": levels,
    }
    c1 = next((lv for lv in levels if lv["concurrency"] == 1 and lv["n"]), None)
    result["p50_c1_over_bare"] = c1["p50"] / bare_stats[service_rt]["p50"] if c1 else None
    result["targets"] = check_targets(levels, bare_stats)
    if show:
        print(format_table(result))
    if json_path:
        Path(json_path).parent.mkdir(parents=True, exist_ok=True)
        Path(json_path).write_text(json.dumps(result, indent=1) + "\n")
    return result


def check_targets(levels: list[dict], bare: dict[str, dict]) -> dict:
    """Each of TARGETS: {"value", "limit", "met"}; value None where the run has no figure for it."""
    lv = {x["concurrency"]: x for x in levels if x["n"]}
    c1, c4 = lv.get(1), lv.get(4)
    vals = {
        "c1_p50_over_bare_cpu_fp32": c1 and "cpu-fp32" in bare and c1["p50"] / bare["cpu-fp32"]["p50"],
        "c1_p50_over_bare_openvino_bf16": c1 and "openvino-bf16" in bare and c1["p50"] / bare["openvino-bf16"]["p50"],
        "c4_requests_per_s": c4 and c4["throughput_rps"],
        "c4_p99_over_p50": c4 and c4["p99"] / c4["p50"],
    }
    out = {}
    for k, limit in TARGETS.items():
        v = vals[k] or None
        met = v is not None and (v >= limit if k == "c4_requests_per_s" else v <= limit)
        out[k] = {"value": None if v is None else round(float(v), 3), "limit": limit, "met": bool(met)}
    return out


def _cpu(lv: dict) -> str:
    srv, cli = lv.get("server_cpu_ms_per_request"), lv.get("client_cpu_ms_per_request")
    return f"{'n/a' if srv is None else f'{srv:.1f}'}+{'n/a' if cli is None else f'{cli:.1f}'}"


def format_table(r: dict) -> str:
    """The run as one table: the bare sessions, then POST /grasp at each concurrency, each p50 also
    as a multiple of each bare session's (CPU fp32, OpenVINO bf16)."""
    bare = r["bare_sessions_ms"]
    yard = list(bare)  # cpu-fp32, openvino-bf16 (openvino-fp32 on a CPU without native bf16), the service's
    lines = [f"POST /grasp latency, model {r['model']}{' (random weights)' if r['random_weights'] else ''}, "
             f"service on {r['provider']} {r['precision']}, {r['requests_per_level']} requests per level, "
             f"intra-op threads {r['intra_op_threads']}, server workers {r['server_workers']}, processes "
             f"{r.get('server_processes', 1)} ({r.get('server', 'uvicorn')}), {r['cpu_count']} CPUs; upload {r.get('upload', 'png')}: "
             f"{r.get('frame', '')}",
             f"{'ms':<28} {'p50':>7} {'p95':>7} {'p99':>7} {'req/s':>7} " + " ".join(f"{'x ' + k:>15}" for k in yard)
             + "  errors  CPU ms/req server+client  server p50 decode/pre/inf/post"]
    for name, b in bare.items():
        lines.append(f"{'bare session ' + name:<28} {b['p50']:7.1f} {b['p95']:7.1f} {b['p99']:7.1f} "
                     f"{b.get('requests_per_s', 1000.0 / b['mean']):7.1f} "
                     + " ".join(f"{b['p50'] / bare[k]['p50']:15.2f}" for k in yard))
    for lv in r["levels"]:
        if not lv["n"]:
            lines.append(f"{'POST /grasp, concurrency ' + str(lv['concurrency']):<28}  no successful request {lv['errors']}")
            continue
        s = lv["server_stage_p50_ms"]
        lines.append(f"{'POST /grasp, concurrency ' + str(lv['concurrency']):<28} {lv['p50']:7.1f} {lv['p95']:7.1f} "
                     f"{lv['p99']:7.1f} {lv['throughput_rps']:7.1f} "
                     + " ".join(f"{lv['p50'] / bare[k]['p50']:15.2f}" for k in yard)
                     + f"  {sum(lv['errors'].values()):6d}  {_cpu(lv):>24}  {s.get('decode', 0):.1f}/"
                     f"{s.get('preprocess', 0):.1f}/{s.get('inference', 0):.1f}/{s.get('postprocess', 0):.1f}")
    if r["p50_c1_over_bare"] is not None:
        lines.append(f"p50 at concurrency 1 / bare session of the same runtime = {r['p50_c1_over_bare']:.2f}")
    for k, t in r["targets"].items():
        op = ">=" if k == "c4_requests_per_s" else "<="
        v = "n/a" if t["value"] is None else f"{t['value']:.2f}"
        lines.append(f"target {k} {op} {t['limit']:g}: {v} ({'met' if t['met'] else 'NOT met'})")
    return "\n".join(lines)


def main(json_path: str | None = None, seed: int = 0, requests: int = 200, models_dir: str = "models",
         model: str = "fsg", threads: int | None = None, workers: int | None = None, url: str | None = None,
         concurrencies=(1, 2, 4, 8), provider: str = "auto", precision: str = "auto", processes: int = 1,
         data: str | None = None, frames: int = 10, upload: str = "png") -> int:
    """Entry point of `fsg bench serve` (fsg_tools.bench.cli); returns 0."""
    run(models_dir, model, requests, seed, tuple(concurrencies), threads, workers, url, json_path,
        provider=provider, precision=precision, processes=processes, data=data, frames=frames, upload=upload)
    return 0


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--json", default=None)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--requests", type=int, default=200)
    ap.add_argument("--models", default="models")
    ap.add_argument("--model", default="fsg")
    ap.add_argument("--threads", type=int, default=None, help="the service's intra-op threads (default: its own)")
    ap.add_argument("--workers", type=int, default=None, help="the service's worker threads (default: its own)")
    ap.add_argument("--processes", type=int, default=1, help="uvicorn worker processes")
    ap.add_argument("--data", default=None, help="send the first --frames scenes of this dataset directory")
    ap.add_argument("--frames", type=int, default=10)
    ap.add_argument("--upload", choices=list(UPLOADS), default="png", help="the formats the clients send")
    ap.add_argument("--url", default=None, help="bench a running service instead of starting one")
    ap.add_argument("--concurrency", type=int, nargs="*", default=[1, 2, 4, 8])
    add_runtime_args(ap)
    a = ap.parse_args()
    sys.exit(main(a.json, a.seed, a.requests, a.models, a.model, a.threads, a.workers, a.url, a.concurrency,
                  a.provider, a.precision, a.processes, a.data, a.frames, a.upload))
