"""`fsg demo` (what `make run` starts; `fsg cell` is the same command): a simulated cell and its
pick loop.

Without `--url` it starts the cell on this machine: the executor worker (`fsg executor run
--adapter sim`, a Zenoh peer listening on loopback, PyBullet UR5 + soft gripper) and the inference
service (`fsg serve`, connected to the executor's Zenoh endpoint so `execute=true` reaches it).
With `--url` it attaches to a running cell (e.g. the compose `demo` profile).

The loop: drop `--objects` test objects on the table (sim reset queryable), then until all are
picked, the table is empty or `--max-failures` attempts in a row failed: capture a frame (camera
queryable), POST /grasp with execute=true, follow the job's status to its final state, print the
pick (object class, primitive, result). Overlays go to `--out`. The cell keeps running until
Ctrl-C unless `--exit` is given; with `--exit` the exit status is 0 only if the loop ran to its end.
"""

from __future__ import annotations

import argparse
import base64
import os
import signal
import subprocess
import sys
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path

DEMO_FAMILIES = ["box", "glass", "coin", "bowl", "card", "bottle", "key", "spoon"]


def register(sub) -> None:
    for name, helptext in (("demo", "a simulated cell and its pick loop (make run)"),
                           ("cell", "same as `fsg demo`")):
        p = sub.add_parser(name, help=helptext)
        p.add_argument("--objects", type=int, default=3, help="objects dropped on the table (0: no demo loop)")
        p.add_argument("--model", default="fsg", help="model the service uses (fsg, ggcnn2-rgbd, ggcnn2-depth)")
        p.add_argument("--gui", action="store_true", help="show the PyBullet GUI (needs a display)")
        p.add_argument("--exit", action="store_true", help="stop the cell after the loop; exit 0 only if it ran to its end")
        p.add_argument("--max-failures", type=int, default=3, help="stop after this many failed attempts in a row")
        p.add_argument("--seed", type=int, default=0, help="scene seed (which objects, where)")
        p.add_argument("--out", default="runs/demo", help="where grasp overlays are written")
        p.add_argument("--record", default=None, metavar="FILE",
                       help="record the pick loop (frames, answers, plans, status events) to FILE (MCAP)")
        p.add_argument("--cell", default="cell1")
        p.add_argument("--url", default=None, help="attach to the service at this URL instead of starting a cell")
        p.add_argument("--connect", action="append", default=None, metavar="ENDPOINT",
                       help="with --url: Zenoh endpoint of the cell (router or executor)")
        p.add_argument("--mode", choices=["peer", "client"], default="peer", help="with --url: Zenoh mode")
        p.add_argument("--host", default="127.0.0.1")
        p.add_argument("--port", type=int, default=8000, help="HTTP port of the started service")
        p.add_argument("--zenoh-port", type=int, default=7447, help="loopback port of the started executor's Zenoh peer")
        p.add_argument("--models", default="models")
        p.add_argument("--rounds", type=int, default=None, help=argparse.SUPPRESS)
        p.set_defaults(func=run)


def run(args) -> int:
    from fsg.net import wait_http
    from fsg_executor.client import ExecutorClient

    if args.rounds is not None:  # the option of the first `fsg cell`
        args.objects = args.rounds
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    if args.url:
        wait_http(args.url.rstrip("/") + "/readyz", 180, interval=0.3)
        with ExecutorClient(args.cell, connect=args.connect, mode=args.mode) as zc:
            ex_id = zc.wait_for_executor(timeout=120)
            summary = pick_loop(args, zc, ex_id, args.url.rstrip("/"), out)
        return 0 if summary.completed else 1

    # Ctrl-C and SIGTERM (docker stop, systemd) stop the cell cleanly, even when SIGINT was
    # inherited as ignored (a background job of a non-interactive shell).
    signal.signal(signal.SIGINT, _interrupt)
    signal.signal(signal.SIGTERM, _interrupt)
    endpoint = f"tcp/127.0.0.1:{args.zenoh_port}"
    py = sys.executable
    procs = []
    env = {**os.environ, "FSG_CELL": args.cell, "FSG_ZENOH_CONNECT": endpoint, "FSG_MODELS_DIR": args.models,
           "FSG_LOG_JSON": "false", "FSG_LOG_LEVEL": os.environ.get("FSG_LOG_LEVEL", "WARNING")}
    try:
        ex_cmd = [py, "-m", "fsg.cli", "executor", "run", "--adapter", "sim", "--cell", args.cell,
                  "--listen", endpoint, "--journal", str(out / "journal.sqlite"), "--seed", str(args.seed)]
        procs.append(subprocess.Popen(ex_cmd + (["--gui"] if args.gui else []), env=env, preexec_fn=_die_with_parent))
        url = f"http://{args.host}:{args.port}"
        with ExecutorClient(args.cell, connect=[endpoint]) as zc:
            # The executor listens first, so the service's Zenoh session connects at once (a plan put
            # before the peers are linked would be lost).
            ex_id = zc.wait_for_executor(timeout=120)
            procs.append(subprocess.Popen([py, "-m", "fsg.cli", "serve", "--host", args.host, "--port",
                                           str(args.port), "--models", args.models], env=env,
                                          preexec_fn=_die_with_parent))
            wait_http(url + "/readyz", 180, interval=0.3)
            print(f"cell {args.cell} up: service {url} (docs {url}/docs, metrics {url}/metrics), Zenoh {endpoint}",
                  flush=True)
            summary = pick_loop(args, zc, ex_id, url, out)
        if args.exit:
            return 0 if summary.completed else 1
        print(f"cell running: service {url}; Ctrl-C to stop", flush=True)
        while all(p.poll() is None for p in procs):
            time.sleep(1)
        return 1
    except KeyboardInterrupt:
        return 0
    finally:
        _stop(procs)


def _die_with_parent() -> None:
    """preexec_fn of the cell's processes: on Linux they get SIGTERM when `fsg demo` dies, even by
    SIGKILL, so no orphaned executor or service is left behind."""
    if sys.platform.startswith("linux"):
        import ctypes

        PR_SET_PDEATHSIG = 1
        ctypes.CDLL("libc.so.6", use_errno=True).prctl(PR_SET_PDEATHSIG, signal.SIGTERM)


def _interrupt(signum, frame) -> None:
    raise KeyboardInterrupt(f"signal {signum}")


def _stop(procs, budget_s: float = 30.0) -> None:
    """SIGTERM every child, wait for all within one shared budget, then SIGKILL what is left."""
    for p in procs:
        if p.poll() is None:
            p.send_signal(signal.SIGTERM)
    deadline = time.monotonic() + budget_s
    for p in procs:
        try:
            p.wait(timeout=max(0.1, deadline - time.monotonic()))
        except subprocess.TimeoutExpired:
            print(f"pid {p.pid} ({' '.join(p.args[3:5])}) did not stop within {budget_s:.0f} s: killed", flush=True)
            p.kill()
            p.wait()


@dataclass
class LoopSummary:
    """Outcome of the pick loop: `completed` is False when it stopped on an error."""

    objects: int
    picks: int = 0
    attempts: int = 0
    completed: bool = False
    stop_reason: str = ""
    records: list[dict] = field(default_factory=list)


class StatusBoard:
    """Every status event of the cell, by job id, from one wildcard subscriber declared before
    any plan is put (so no early event of a job is missed)."""

    def __init__(self, zc):
        from fsg import keys
        from fsg.schemas import StatusEvent, loads

        self._events: dict[str, dict[int, object]] = {}
        self._cv = threading.Condition()

        def on_sample(sample) -> None:
            try:
                ev = loads(StatusEvent, sample.payload.to_bytes())
            except Exception:  # noqa: BLE001 - foreign payloads are ignored
                return
            with self._cv:
                self._events.setdefault(ev.job_id, {})[ev.seq] = ev
                self._cv.notify_all()

        self._sub = zc.session.declare_subscriber(keys.status_all(zc.cell), on_sample)
        self._zc = zc

    def follow(self, job_id: str, on_event, timeout: float):
        """Call on_event for each event of the job in order; return the final one."""
        shown, t_end, next_poll = 0, time.monotonic() + timeout, time.monotonic() + 2.0
        while True:
            with self._cv:
                evs = [e for _, e in sorted(self._events.get(job_id, {}).items())]
            for ev in evs[shown:]:
                on_event(ev)
            shown = len(evs)
            final = next((e for e in evs if e.final), None)
            if final is not None:
                return final
            now = time.monotonic()
            if now >= t_end:
                raise TimeoutError(f"job {job_id}: no final status within {timeout:.0f} s")
            if now >= next_poll:  # catch-up from the executor's journal
                last = self._zc.last_status(job_id, timeout=1.0)
                if last is not None:
                    with self._cv:
                        self._events.setdefault(job_id, {}).setdefault(last.seq, last)
                next_poll = now + 2.0
            with self._cv:
                self._cv.wait(0.1)

    def close(self) -> None:
        self._sub.undeclare()


def _objects_left(zc, ex_id: str) -> int | None:
    states = zc.state(ex_id, timeout=2.0)
    return states[0].objects_on_table if states else None


def _recorder(args, zc):
    """The Recorder of `--record FILE` and its Zenoh tap (plans, status), or (None, None)."""
    if not getattr(args, "record", None):
        return None, None
    from fsg.recording import Recorder

    from .record import CellTap

    rec = Recorder(args.record, library="fsg demo")
    return rec, CellTap(zc.session, zc.cell, rec, "sim0")


def pick_loop(args, zc, ex_id: str, url: str, out: Path) -> LoopSummary:
    """Drop `args.objects` objects, then pick until the table is clear or `max_failures` in a row."""
    import logging

    from fsg.geometry import PinholeCamera, TablePlane
    from fsg.grasp_client import FailedGrasps, GraspClient

    logging.getLogger("httpx").setLevel(logging.WARNING)
    n = max(0, int(args.objects))
    summary = LoopSummary(objects=n)
    if n == 0:
        summary.completed, summary.stop_reason = True, "no objects asked for"
        return summary
    fams = [DEMO_FAMILIES[(args.seed + i) % len(DEMO_FAMILIES)] for i in range(n)]
    dropped = zc.reset_scene(ex_id, fams, seed=args.seed)
    print(f"dropped {len(dropped)} objects: {', '.join(o['shape_id'] for o in dropped)}", flush=True)
    board = StatusBoard(zc)
    recorder, tap = _recorder(args, zc)
    fails_in_row, max_attempts = 0, 2 * n + args.max_failures
    memory = FailedGrasps()  # the next request avoids the spots that failed since the last pick
    try:
        with GraspClient(url) as http:
            while True:
                left = _objects_left(zc, ex_id)
                if summary.picks >= n or left == 0:
                    lost = n - summary.picks
                    summary.stop_reason = "table clear" + (f" ({lost} left the drop area unpicked)" if lost else "")
                    break
                if fails_in_row >= args.max_failures:
                    summary.stop_reason = f"{fails_in_row} failed attempts in a row"
                    break
                if summary.attempts >= max_attempts:
                    summary.stop_reason = f"{max_attempts} attempts"
                    break
                i = summary.attempts
                summary.attempts += 1
                frame = zc.capture("sim0")
                frame_seq = recorder.frame(frame) if recorder else None
                cam = PinholeCamera(frame.intrinsics, frame.T_world_camera)
                plane = TablePlane.from_coefficients(frame.table_plane) if frame.table_plane else None
                ans = http.grasp(frame.rgb, frame.depth_m(), cam, plane, model=args.model, top_k=3,
                                 execute=True, overlay=True, avoid=memory.param())
                if ans.get("overlay_png_base64"):
                    (out / f"pick{i}.png").write_bytes(base64.b64decode(ans["overlay_png_base64"]))
                if recorder:
                    recorder.answer(ans, frame_seq)
                rec = {"attempt": i, "job_id": ans.get("job_id"), "success": False}
                if not ans["grasps"] or ans.get("job_id") is None:
                    rec["reason"] = "no grasp found" if not ans["grasps"] else "top grasp has no world pose"
                    print(f"pick {i}: {rec['reason']}", flush=True)
                    summary.records.append(rec)
                    fails_in_row += 1
                    continue
                top = ans["grasps"][0]
                print(f"pick {i}: grasp q={top['quality']:.2f} h*={1000 * (top['height']['predicted_m'] or 0):.0f} mm "
                      f"-> job {ans['job_id']}", flush=True)
                seen = []

                def show(e, seen=seen):
                    seen.append(e)
                    print(f"  {e.seq:2d} {e.state.value}{' - ' + e.reason if e.reason else ''}", flush=True)

                final = board.follow(ans["job_id"], show, 180)
                if tap:
                    tap.poll()  # the frame after the job and the executor's state
                obj = (final.detail or {}).get("object") or {}
                prim = next((e.primitive.name for e in seen if e.primitive), None) or top["primitive"]["name"] or "-"
                rec.update(success=final.state.value == "succeeded", object=obj.get("shape_id"),
                           family=obj.get("family"), primitive=prim, reason=final.reason or "")
                summary.records.append(rec)
                result = "picked" if rec["success"] else f"failed ({final.reason})"
                print(f"pick {i}: {obj.get('family', '?')} ({obj.get('shape_id', 'unknown object')}), "
                      f"primitive {prim}: {result}", flush=True)
                if rec["success"]:
                    summary.picks += 1
                    fails_in_row = 0
                    memory.succeeded()
                else:
                    fails_in_row += 1
                    memory.failed(top)
        summary.completed = True
    finally:
        board.close()
        if recorder:
            tap.close()
            recorder.close()
            size = recorder.path.stat().st_size
            print(f"recorded to {recorder.path} ({size / 1e6:.2f} MB)", flush=True)
    print(f"summary: picked {summary.picks}/{n} objects in {summary.attempts} attempts "
          f"(clearance {100 * summary.picks / n:.0f}%, stopped: {summary.stop_reason})", flush=True)
    return summary
