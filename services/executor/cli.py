"""`fsg executor run|state` and `fsg status` (registered by fsg.cli; `fsg executor hand-check` is a
tool, fsg_tools.handcheck, added to these sub-commands)."""

from __future__ import annotations

import argparse
import dataclasses
import json
import logging
import signal
import sys

from .adapters import make_adapter

log = logging.getLogger("fsg.executor")


def _zenoh_args(p: argparse.ArgumentParser, listen_default: bool) -> None:
    p.add_argument("--cell", default=None, help="cell name (default cell1 / FSG_EXECUTOR_CELL)")
    p.add_argument("--mode", choices=["peer", "client"], default=None, help="Zenoh mode (client: via a router)")
    p.add_argument("--listen", action="append", default=None, metavar="ENDPOINT",
                   help="Zenoh listen endpoint, repeatable" + (" (default tcp/127.0.0.1:7447)" if listen_default else ""))
    p.add_argument("--connect", action="append", default=None, metavar="ENDPOINT",
                   help="Zenoh endpoint to connect to (a router or a peer), repeatable")
    p.add_argument("--multicast-scouting", action="store_true", default=None, help="enable multicast scouting")


def register(subparsers) -> None:
    ex = subparsers.add_parser("executor", help="the executor worker (Zenoh plans -> robot)")
    exsub = ex.add_subparsers(dest="executor_command", metavar="SUBCOMMAND")

    run = exsub.add_parser("run", help="run the executor worker until SIGTERM / Ctrl-C")
    run.add_argument("--adapter", choices=["sim", "ur-rtde"], default=None)
    run.add_argument("--executor-id", default=None)
    _zenoh_args(run, listen_default=True)
    run.add_argument("--journal", default=None, help="SQLite journal path (default executor-journal.sqlite)")
    run.add_argument("--queue", type=int, default=None, help="queue capacity")
    run.add_argument("--scene", default=None,
                     help="sim: object families (or --objects-file names) to drop at start, comma-separated")
    run.add_argument("--objects-file", default=None, metavar="FILE",
                     help="sim: YAML / JSON file of user objects (name, mesh, scale, material, mass_kg); "
                          "--scene and the sim reset accept their names")
    run.add_argument("--seed", type=int, default=None, help="sim: world seed")
    run.add_argument("--sensor", choices=["fuzzy", "ideal"], default=None, help="sim: depth sensor model")
    run.add_argument("--camera-id", default=None, help="sim: id of the served camera (default sim0)")
    run.add_argument("--gui", action="store_true", default=None, help="sim: show the PyBullet GUI (needs a display)")
    run.add_argument("--hold-s", type=float, default=None, help="hold time after lifting (s, default 2)")
    run.add_argument("--ur-host", default=None, help="ur-rtde: robot or URSim address")
    run.set_defaults(func=_cmd_run)

    st = exsub.add_parser("state", help="query the executors' state")
    _zenoh_args(st, listen_default=False)
    st.set_defaults(func=_cmd_state)

    ex.subcommands = exsub  # tools add theirs here (`hand-check`: fsg_tools.handcheck)

    ex.set_defaults(func=lambda a: (ex.print_help(), 2)[1])

    status = subparsers.add_parser("status", help="print the status events of a cell (Zenoh subscriber)")
    _zenoh_args(status, listen_default=False)
    status.add_argument("--job", default=None, help="only this job id")
    status.add_argument("--follow", action="store_true", help="keep printing until Ctrl-C")
    status.add_argument("--json", action="store_true", help="print raw JSON events")
    status.add_argument("--timeout", type=float, default=5.0, help="without --follow: listen this long (s)")
    status.set_defaults(func=_cmd_status)


def build_config(args):
    from .config import ExecutorConfig
    cfg = ExecutorConfig()
    upd = {}
    for attr, field in (("cell", "cell"), ("adapter", "adapter"), ("executor_id", "executor_id"),
                        ("journal", "journal_path"), ("queue", "queue_capacity")):
        v = getattr(args, attr, None)
        if v is not None:
            upd[field] = v
    cfg = cfg.model_copy(update=upd)
    z = cfg.zenoh.model_copy()
    if getattr(args, "mode", None):
        z.mode = args.mode
    if getattr(args, "listen", None):
        z.listen = args.listen
    if getattr(args, "connect", None):
        z.connect = args.connect
    if getattr(args, "multicast_scouting", None):
        z.multicast_scouting = True
    sim = cfg.sim.model_copy()
    for attr in ("scene", "seed", "sensor", "camera_id", "gui", "objects_file"):
        v = getattr(args, attr, None)
        if v is not None:
            setattr(sim, attr, v)
    motion = cfg.motion
    if getattr(args, "hold_s", None) is not None:
        motion = dataclasses.replace(motion, hold_s=args.hold_s)
    ur = cfg.ur.model_copy()
    if getattr(args, "ur_host", None):
        ur.host = args.ur_host
    return cfg.model_copy(update={"zenoh": z, "sim": sim, "motion": motion, "ur": ur})


# the adapter of a config: the one factory of fsg_executor.adapters
build_adapter = make_adapter


def _cmd_run(args) -> int:
    from .worker import Worker
    cfg = build_config(args)
    try:
        adapter = build_adapter(cfg)
    except ValueError as exc:  # ObjectsFileError, an unknown --scene family
        print(f"error: {exc}", file=sys.stderr)
        return 2
    worker = Worker(cfg, adapter)

    def _on_signal(signum, _frame):
        log.info("signal %d: stopping", signum)
        worker.request_stop()

    signal.signal(signal.SIGTERM, _on_signal)
    signal.signal(signal.SIGINT, _on_signal)
    worker.start()
    print(f"READY {cfg.executor_id} {cfg.cell}", flush=True)
    worker.run_forever()
    return 0


def _client(args):
    from .client import ExecutorClient
    cell = args.cell or "cell1"
    connect = args.connect or ["tcp/127.0.0.1:7447"]
    return ExecutorClient(cell, connect=connect, listen=args.listen or [], mode=args.mode or "peer",
                          multicast_scouting=bool(args.multicast_scouting))


def _cmd_state(args) -> int:
    with _client(args) as c:
        states = c.state()
        for s in states:
            print(s.model_dump_json())
        return 0 if states else 1


def _cmd_status(args) -> int:
    import threading

    from fsg import keys
    from fsg.schemas import StatusEvent, loads
    done = threading.Event()

    def on_sample(sample):
        raw = sample.payload.to_bytes()
        try:
            ev = loads(StatusEvent, raw)
        except Exception:  # noqa: BLE001
            print(f"{sample.key_expr}: unparsable {raw[:80]!r}", flush=True)
            return
        if args.json:
            print(raw.decode(), flush=True)
        else:
            extra = f" primitive={ev.primitive.name} close={ev.primitive.close_height_m * 1000:.1f}mm" if ev.primitive else ""
            reason = f" reason={json.dumps(ev.reason)}" if ev.reason else ""
            print(f"{ev.stamp:.3f} {ev.job_id} #{ev.seq} {ev.state.value}{extra}{reason}", flush=True)
        if args.job and ev.final and not args.follow:
            done.set()

    cell = args.cell or "cell1"
    with _client(args) as c:
        key = keys.status(cell, args.job) if args.job else keys.status_all(cell)
        sub = c.session.declare_subscriber(key, on_sample)
        print(f"listening on {key}", file=sys.stderr, flush=True)
        try:
            if args.follow:
                signal.signal(signal.SIGTERM, lambda *_: done.set())
                while not done.wait(0.5):
                    pass
            else:
                done.wait(args.timeout)
        except KeyboardInterrupt:
            pass
        finally:
            sub.undeclare()
    return 0


if __name__ == "__main__":  # pragma: no cover
    from fsg.cli import main
    sys.exit(main())
