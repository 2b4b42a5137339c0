"""`fsg cell` (what `make run` starts): a whole simulated cell on this machine, plus a demo.

Processes: the executor worker (`fsg executor run --adapter sim`, a Zenoh peer listening on
loopback, PyBullet UR5 + soft gripper) and the inference service (`fsg serve`, connecting to the
executor's Zenoh endpoint so `execute=true` reaches it). The demo then runs the whole loop
`--rounds` times: drop a test object (sim reset queryable), capture a frame from the camera
queryable, POST /grasp with execute=true, follow the job's status until its final state. Grasp
overlays are written to `--out`. The cell keeps running until Ctrl-C unless `--exit` is given.
"""

from __future__ import annotations

import base64
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

DEMO_FAMILIES = ["box", "glass", "coin", "bowl", "card", "bottle", "key", "spoon"]


def register(sub) -> None:
    p = sub.add_parser("cell", help="start a simulated cell (executor + service) and run a demo (make run)")
    p.add_argument("--cell", default="cell1")
    p.add_argument("--host", default="127.0.0.1")
    p.add_argument("--port", type=int, default=8000, help="HTTP port of the inference service")
    p.add_argument("--zenoh-port", type=int, default=7447, help="loopback port of the executor's Zenoh peer")
    p.add_argument("--models", default="models")
    p.add_argument("--model", default="fsg")
    p.add_argument("--rounds", type=int, default=3, help="demo rounds (0: none)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--out", default="runs/demo", help="where grasp overlays are written")
    p.add_argument("--exit", action="store_true", help="stop the cell after the demo")
    p.set_defaults(func=run)


def _wait_http(url: str, timeout: float) -> None:
    import httpx

    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        try:
            if httpx.get(url, timeout=2.0).status_code == 200:
                return
        except httpx.HTTPError:
            pass
        time.sleep(0.3)
    raise RuntimeError(f"{url} not ready after {timeout:.0f} s")


def run(args) -> int:
    from fsg_executor.client import ExecutorClient

    endpoint = f"tcp/127.0.0.1:{args.zenoh_port}"
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    py = sys.executable
    procs = []
    env = {**os.environ, "FSG_CELL": args.cell, "FSG_ZENOH_CONNECT": endpoint, "FSG_MODELS_DIR": args.models,
           "FSG_LOG_JSON": "false"}
    try:
        procs.append(subprocess.Popen([py, "-m", "fsg.cli", "executor", "run", "--adapter", "sim", "--cell", args.cell,
                                       "--listen", endpoint, "--journal", str(out / "journal.sqlite"),
                                       "--seed", str(args.seed)], env=env))
        url = f"http://{args.host}:{args.port}"
        with ExecutorClient(args.cell, connect=[endpoint]) as zc:
            # The executor listens first, so the service's Zenoh session connects at once (a plan put
            # before the peers are linked would be lost).
            ex_id = zc.wait_for_executor(timeout=120)
            procs.append(subprocess.Popen([py, "-m", "fsg.cli", "serve", "--host", args.host, "--port",
                                           str(args.port), "--models", args.models], env=env))
            _wait_http(url + "/readyz", 180)
            print(f"cell {args.cell} up: service {url} (docs {url}/docs, metrics {url}/metrics), Zenoh {endpoint}",
                  flush=True)
            _demo(args, zc, ex_id, url, out)
        if args.exit:
            return 0
        print("cell running; Ctrl-C to stop", flush=True)
        while all(p.poll() is None for p in procs):
            time.sleep(1)
        return 1
    except KeyboardInterrupt:
        return 0
    finally:
        for p in procs:
            if p.poll() is None:
                p.send_signal(signal.SIGTERM)
        for p in procs:
            try:
                p.wait(timeout=30)
            except subprocess.TimeoutExpired:
                p.kill()


def _demo(args, zc, ex_id: str, url: str, out: Path) -> None:
    """`--rounds` times: drop an object, capture, POST /grasp execute=true, follow the job."""
    from .geometry import CameraIntrinsics, PinholeCamera, TablePlane
    from .grasp_client import GraspClient

    with GraspClient(url) as http:
        for i in range(args.rounds):
            fam = DEMO_FAMILIES[i % len(DEMO_FAMILIES)]
            objs = zc.reset_scene(ex_id, [fam], seed=args.seed + i)
            frame = zc.capture("sim0")
            k = frame.intrinsics
            cam = PinholeCamera(CameraIntrinsics(k.fx, k.fy, k.cx, k.cy, k.width, k.height, k.depth_scale),
                                frame.T_world_camera)
            plane = TablePlane.from_coefficients(frame.table_plane) if frame.table_plane else None
            ans = http.grasp(frame.rgb, frame.depth_m(), cam, plane, model=args.model, top_k=3,
                             execute=True, overlay=True)
            if ans.get("overlay_png_base64"):
                (out / f"round{i}.png").write_bytes(base64.b64decode(ans["overlay_png_base64"]))
            top = ans["grasps"][0]
            print(f"round {i}: {objs[0]['shape_id']} -> grasp q={top['quality']:.2f} "
                  f"h*={1000 * (top['height']['predicted_m'] or 0):.0f} mm primitive {top['primitive']['name']}, "
                  f"job {ans['job_id']}", flush=True)
            if ans["job_id"] is None:
                print("  no plan: the top grasp has no world pose", flush=True)
                continue
            f = zc.follow(ans["job_id"], on_event=lambda e: print(f"  {e.seq:2d} {e.state.value}"
                                                                  f"{' - ' + e.reason if e.reason else ''}",
                                                                  flush=True))
            try:
                f.wait_final(180)
            finally:
                f.close()
