"""`fsg bench serve --transport zenoh`: grasp queries over Zenoh (fsg.grasp_query) at concurrency
1, 4, 8 against 1 and 2 service replicas on loopback, next to POST /grasp on the same process.

Each replica is its own service process (uvicorn, as fsg_tools.bench.serve_bench starts one)
declaring `fsg/<cell>/grasp` on a Zenoh peer listening on a free loopback port; the client is one
peer connected to every replica (multicast scouting off), its callers sharing the session. A
query carries the frame (fsg.frames: rgb8 + uint16 depth, 1.5 MB at 640 x 480, the synthetic
scene of serve_bench) with the options in the attachment, as a camera-side client would send it.
With 2 replicas the client spreads the queries round robin (ZenohGraspClient(spread=True)):
Zenoh's BEST_MATCHING alone sends every query to the same replica. The HTTP figures (1 replica
only: several need a proxy in front) post the same scene as PNG rgb + 16-bit PNG depth. Latency
is the client's (ms), throughput requests/s over the level's wall time. On a 2-core machine a
second replica competes for the same cores: its gain is bounded by them.
"""

from __future__ import annotations

import json
import os
import threading
import time
from pathlib import Path

import numpy as np
from fsg.net import free_port

from .serve_bench import ServiceProcess, _pct, encode_request, ensure_model, run_level, synthetic_frame

CELL = "bench"


class Replica(ServiceProcess):
    """One service process with the grasp queryable on a listening Zenoh peer (replica id r<i>)."""

    def __init__(self, index: int, models_dir: Path, model: str, threads: int, workers: int, queue: int,
                 provider: str, precision: str):
        self.replica_id = f"r{index}"
        self.endpoint = f"tcp/127.0.0.1:{free_port()}"
        super().__init__(models_dir, model, threads, workers, queue, provider, precision,
                         extra_env={"FSG_GRASP_QUERYABLE": "true", "FSG_CELL": CELL, "FSG_REPLICA_ID": self.replica_id,
                                    "FSG_ZENOH_LISTEN": self.endpoint})


def run_level_zenoh(client, frame: bytes, options: dict, concurrency: int, requests: int) -> dict:
    """`requests` frame queries split over `concurrency` callers on one session; client latency (ms)."""
    from fsg.grasp_query import GraspQueryError

    lat: list[float] = []
    server_t: list[dict] = []
    errors: dict[str, int] = {}
    replicas: dict[str, int] = {}
    lock = threading.Lock()
    per = [requests // concurrency + (1 if i < requests % concurrency else 0) for i in range(concurrency)]

    def caller(n: int):
        for _ in range(n):
            t = time.perf_counter()
            try:
                answer, rid = client.grasp_reply(frame=frame, timeout=120, **options)
            except GraspQueryError as exc:
                with lock:
                    errors[exc.code] = errors.get(exc.code, 0) + 1
                continue
            dt = (time.perf_counter() - t) * 1e3
            with lock:
                lat.append(dt)
                server_t.append(answer["timings_ms"])
                replicas[str(rid)] = replicas.get(str(rid), 0) + 1

    t0 = time.perf_counter()
    ts = [threading.Thread(target=caller, args=(n,)) for n in per if n > 0]
    for t in ts:
        t.start()
    for t in ts:
        t.join()
    wall = time.perf_counter() - t0
    stages = {k: float(np.median([s[k] for s in server_t])) for k in server_t[0]} if server_t else {}
    return {"concurrency": concurrency, **(_pct(lat) if lat else {"n": 0}), "throughput_rps": len(lat) / wall,
            "errors": errors, "replicas": dict(sorted(replicas.items())), "server_stage_p50_ms": stages}


def _connect(replicas: list[Replica], spread: bool, timeout: float = 60.0):
    """(session, client) connected to every replica, once each one is seen alive and answers."""
    import zenoh
    from fsg.grasp_query import GraspNoReply, ZenohGraspClient
    from fsg.zenoh_config import zenoh_config

    session = zenoh.open(zenoh_config("peer", [r.endpoint for r in replicas], [], False))
    client = ZenohGraspClient(session, CELL, spread=spread)
    t_end = time.monotonic() + timeout
    want = {r.replica_id for r in replicas}
    while time.monotonic() < t_end and spread and set(client.replicas) != want:
        time.sleep(0.05)
    warm = _frame_bytes(*synthetic_frame(1))
    for r in replicas:  # each one answers (and is warm) before the clock starts
        while True:
            try:
                client.grasp_reply(frame=warm, replica=r.replica_id, timeout=30)
                break
            except GraspNoReply:
                if time.monotonic() > t_end:
                    session.close()
                    raise RuntimeError(f"replica {r.replica_id} never answered on Zenoh") from None
    return session, client


def _frame_bytes(rgb: np.ndarray, depth_m: np.ndarray) -> bytes:
    """The frames.py payload of the synthetic scene: rgb8, uint16 depth in mm (D435-like camera)."""
    from fsg.frames import RGBDFrame, encode_frame
    from fsg.geometry import CameraIntrinsics

    k = CameraIntrinsics(609.7, 608.6, 324.0, 227.5, rgb.shape[1], rgb.shape[0], 0.001)
    return encode_frame(RGBDFrame(rgb, np.round(depth_m * 1000).astype(np.uint16), k, camera_id="bench"))


def run(models_dir: str | Path = "models", model: str = "fsg", requests: int = 200, seed: int = 0,
        concurrencies=(1, 4, 8), replica_counts=(1, 2), threads: int = 0, workers: int = 1,
        json_path: str | None = None, show: bool = True, provider: str = "auto", precision: str = "auto") -> dict:
    import logging

    logging.getLogger("httpx").setLevel(logging.WARNING)
    mdir, random_weights = ensure_model(Path(models_dir), model, seed)
    rgb, depth = synthetic_frame(seed)
    frame = _frame_bytes(rgb, depth)
    files = encode_request(rgb, depth)
    options = {"model": model, "top_k": 5}
    configs = []
    for n in replica_counts:
        reps = [Replica(i, mdir, model, threads, workers, max(concurrencies) * 2, provider, precision)
                for i in range(n)]
        session = None
        try:
            for r in reps:
                r.wait_ready()
            session, client = _connect(reps, spread=n > 1)
            cfg = {"replicas": n, "spread": n > 1, "zenoh": [], "http": []}
            for c in concurrencies:
                cfg["zenoh"].append(run_level_zenoh(client, frame, options, c, requests))
                if n == 1:
                    cfg["http"].append(run_level(reps[0].url, files, options, c, requests))
            configs.append(cfg)
        finally:
            if session is not None:
                session.close()
            for r in reps:
                r.close()
    result = {"benchmark": "serve-zenoh", "model": model, "random_weights": random_weights,
              "requests_per_level": requests, "seed": seed, "intra_op_threads": threads, "server_workers": workers,
              "cpu_count": os.cpu_count(), "query_target": "BEST_MATCHING", "consolidation": "NONE",
              "frame": "640x480 synthetic box scene; zenoh: fsg.frames rgb8 + uint16 depth; http: PNG + 16-bit PNG",
              "configs": configs}
    if show:
        print(format_table(result))
    if json_path:
        Path(json_path).parent.mkdir(parents=True, exist_ok=True)
        Path(json_path).write_text(json.dumps(result, indent=1) + "\n")
    return result


def format_table(r: dict) -> str:
    lines = [f"grasp latency over Zenoh and HTTP, model {r['model']}{' (random weights)' if r['random_weights'] else ''}, "
             f"{r['requests_per_level']} requests per level, intra-op threads {r['intra_op_threads']}, "
             f"server workers {r['server_workers']} per replica, {r['cpu_count']} CPUs; query target "
             f"{r['query_target']}, consolidation {r['consolidation']}",
             f"{'replicas':>8} {'transport':>9} {'conc':>4} {'p50':>8} {'p95':>8} {'req/s':>7}  errors  answered by"]
    for cfg in r["configs"]:
        for transport in ("zenoh", "http"):
            for lv in cfg[transport]:
                head = f"{cfg['replicas']:>8} {transport:>9} {lv['concurrency']:>4}"
                if not lv["n"]:
                    lines.append(f"{head}  no successful request {lv['errors']}")
                    continue
                by = ", ".join(f"{k} {v}" for k, v in lv.get("replicas", {}).items()) or "-"
                lines.append(f"{head} {lv['p50']:8.1f} {lv['p95']:8.1f} {lv['throughput_rps']:7.1f}  "
                             f"{sum(lv['errors'].values()):6d}  {by}")
    return "\n".join(lines)


def main(json_path: str | None = None, seed: int = 0, requests: int = 200, models_dir: str = "models",
         model: str = "fsg", threads: int = 0, workers: int = 1, concurrencies=(1, 4, 8), replica_counts=(1, 2),
         provider: str = "auto", precision: str = "auto") -> int:
    """Entry point of `fsg bench serve --transport zenoh` (fsg_tools.bench.cli); returns 0."""
    run(models_dir, model, requests, seed, tuple(concurrencies), tuple(replica_counts), threads, workers, json_path,
        provider=provider, precision=precision)
    return 0
