"""`fsg record --out FILE.mcap`: record what a cell does over Zenoh into an MCAP file
(fsg.recording): the plans on fsg/<cell>/plans and every job's status events as they arrive, and a
camera frame and the executors' states every `--frame-period` seconds, until Ctrl-C / SIGTERM or
`--duration`. Answers of the service are recorded where they are seen: `fsg demo --record FILE`
writes each answer with the frame it was computed on.

    fsg record --out runs/cell1.mcap --connect tcp/127.0.0.1:7447 --frame-period 1

`CellTap` is the Zenoh side, shared with `fsg demo --record`.
"""

from __future__ import annotations

import signal
import sys
import threading
import time


class CellTap:
    """Subscribers on a session writing plans and status events into a Recorder, and `poll()` for
    a camera frame and the executor states (queryables)."""

    def __init__(self, session, cell: str, recorder, camera: str = "*"):
        from fsg import keys
        from fsg.schemas import GraspPlan, StatusEvent, loads

        self.session, self.cell, self.rec, self.camera = session, cell, recorder, camera

        def on(cls, write):
            def cb(sample):
                try:
                    msg = loads(cls, sample.payload.to_bytes())
                except Exception:  # noqa: BLE001 - foreign payloads are not recorded
                    return
                write(msg)
            return cb

        self._subs = [session.declare_subscriber(keys.plans(cell), on(GraspPlan, recorder.plan)),
                      session.declare_subscriber(keys.status_all(cell), on(StatusEvent, recorder.status))]

    def poll(self, frames: bool = True, timeout: float = 5.0) -> None:
        from fsg import keys
        from fsg.frames import decode_frame
        from fsg.schemas import ExecutorState, loads

        if frames:
            key = keys.camera_frame_all(self.cell) if self.camera == "*" else keys.camera_frame(self.cell, self.camera)
            for r in self.session.get(key, timeout=timeout):
                if r.ok is not None:
                    self.rec.frame(decode_frame(r.ok.payload.to_bytes()))
                    break
        for r in self.session.get(keys.executor_state_all(self.cell), timeout=min(timeout, 2.0)):
            if r.ok is not None:
                try:
                    self.rec.executor_state(loads(ExecutorState, r.ok.payload.to_bytes()))
                except Exception:  # noqa: BLE001
                    pass

    def close(self) -> None:
        for s in self._subs:
            s.undeclare()


def register(sub) -> None:
    p = sub.add_parser("record", help="record a cell's frames, plans, status events and executor states (MCAP)")
    p.add_argument("--out", required=True, help="the recording (.mcap), overwritten")
    p.add_argument("--cell", default="cell1")
    p.add_argument("--connect", action="append", default=None, metavar="ENDPOINT",
                   help="Zenoh endpoint to connect to, e.g. tcp/127.0.0.1:7447 (repeatable)")
    p.add_argument("--mode", choices=["peer", "client"], default="peer")
    p.add_argument("--zenoh-config", default=None, metavar="FILE",
                   help="Zenoh JSON5 config (credentials, TLS); default $FSG_ZENOH_CONFIG")
    p.add_argument("--camera", default="*", help="camera id of the frames (default: any camera of the cell)")
    p.add_argument("--frame-period", type=float, default=1.0,
                   help="seconds between recorded frames and executor states (0: no frames)")
    p.add_argument("--duration", type=float, default=0.0, help="stop after this many seconds (0: Ctrl-C)")
    p.set_defaults(func=run)


def run(args) -> int:
    import zenoh
    from fsg.keys import segment
    from fsg.recording import Recorder
    from fsg.zenoh_config import zenoh_config

    try:
        segment(args.cell, "--cell")
        if args.camera != "*":
            segment(args.camera, "--camera")
    except ValueError as exc:
        print(f"fsg record: {exc}", file=sys.stderr)
        return 2
    if args.frame_period < 0 or args.duration < 0:
        print("fsg record: --frame-period and --duration must be >= 0", file=sys.stderr)
        return 2
    stop = threading.Event()
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda *_: stop.set())
    try:
        rec = Recorder(args.out, library="fsg record")
    except OSError as exc:
        print(f"fsg record: --out {args.out}: {exc.strerror}", file=sys.stderr)
        return 2
    try:
        conf = zenoh_config(args.mode, list(args.connect or []), [] if args.mode == "peer" else None, False,
                            args.zenoh_config)
    except ValueError as exc:  # fsg.zenoh_config.ZenohConfigError names the file
        rec.close()
        print(f"fsg record: --zenoh-config: {exc}", file=sys.stderr)
        return 2
    session = zenoh.open(conf)
    tap = CellTap(session, args.cell, rec, args.camera)
    print(f"recording cell {args.cell} to {args.out}; Ctrl-C to stop", flush=True)
    t0 = time.monotonic()
    try:
        while not stop.is_set():
            if args.duration and time.monotonic() - t0 >= args.duration:
                break
            tap.poll(frames=args.frame_period > 0)
            stop.wait(args.frame_period if args.frame_period > 0 else 1.0)
    finally:
        tap.close()
        session.close()
        rec.close()
    size = rec.path.stat().st_size
    counts = ", ".join(f"{n} {t}" for t, n in sorted(rec.counts.items()))
    print(f"recorded {time.monotonic() - t0:.1f} s to {args.out} ({size / 1e6:.2f} MB): {counts or 'nothing'}",
          flush=True)
    return 0


if __name__ == "__main__":  # pragma: no cover
    from fsg.cli import main

    sys.exit(main(["record", *sys.argv[1:]]))
