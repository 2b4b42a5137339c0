"""`fsg bench grasp | height | model | serve | soak | all` (every one takes --json PATH and --seed)."""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

from fsg.ort_session import add_runtime_args

FULL = {"trials": 5, "height_trials": 5, "model_repeats": 50, "serve_requests": 200, "clutter_objects": 5,
        "clutter_rounds": 10}
REDUCED = {"trials": 1, "height_trials": 2, "model_repeats": 10, "serve_requests": 20, "objects": 6,
           "clutter_objects": 3, "clutter_rounds": 1}


def _common(q, default_json) -> None:
    q.add_argument("--json", default=None, help=f"write the figures as JSON (default {default_json})")
    q.add_argument("--seed", type=int, default=0, help="trial seed (same seed, same scenes)")
    q.add_argument("--models", default="models", help="directory of ONNX models and cards")
    q.add_argument("--out", default="bench-results", help="output directory (Markdown, PNG)")


def _register_grasp(bs) -> None:
    g = bs.add_parser("grasp", help="Table I: closed-loop grasp success in simulation")
    _common(g, "bench-results/grasp_bench.json")
    g.add_argument("--model", action="append", dest="methods", default=None,
                   help="method to run (repeatable): fsg, ggcnn2-rgbd, ggcnn2-depth, or an ablation "
                        "(fsg-no-primitives, fsg-z-predicted, fsg-z-consistent, fsg-z-fused, fsg-ideal-sensor, fsg-sigma-off)")
    g.add_argument("--trials", type=int, default=FULL["trials"], help="trials per object (paper: 5)")
    g.add_argument("--objects", nargs="*", default=None, help="shape ids or families (default: all 24)")
    g.add_argument("--objects-file", default=None, metavar="FILE",
                   help="run on the objects of this YAML / JSON file only (name, mesh, scale, material, "
                        "mass_kg; fsg.sim.user_objects), --trials each, instead of the 24 test objects")
    g.add_argument("--ablations", action="store_true", help="also run the ablations")
    g.add_argument("--sigma-k", type=float, default=None, metavar="K",
                   help="the executor hand's sigma_k for every method (fsg.primitives.HandConstants: grasp over "
                        "h* +- K sigma; default: the executor's configured value, 0 unless FSG_EXECUTOR_HAND__SIGMA_K "
                        "is set); the results' JSON records the hand under 'hand'")
    g.add_argument("--height-sigma", choices=["on", "off"], default="on",
                   help="off: plans leave out the height's sigma, so the primitive choice ignores the "
                        "uncertainty (labels get ' (sigma off)'; the ablation fsg-sigma-off does it for FSG alone)")
    g.add_argument("--sensor", choices=["fuzzy", "stereo", "mix"], default=None,
                   help="the world's camera renders with this sensor model for every method but one on its own "
                        "ideal sensor (fsg-ideal-sensor); default fuzzy, and in the random world mix (the draw's: "
                        "40%% stereo); mix needs --world random")
    g.add_argument("--world", choices=["fixed", "random"], default="fixed",
                   help="random: per trial (per round in clutter mode) a camera, light, table and sensor drawn "
                        "from its seed (fsg.sim.randomise), the same for every method; the service gets the drawn "
                        "intrinsics and the recorded extrinsic (small calibration error). Default fixed: the layout")
    g.add_argument("--clutter", type=int, default=0, metavar="N",
                   help="clutter mode: drop N objects per round and clear the table (default 0: isolated objects)")
    g.add_argument("--rounds", type=int, default=10, help="clutter mode: rounds per method")
    g.add_argument("--max-failures", type=int, default=3, help="clutter mode: stop a round after K failures in a row")
    g.add_argument("--avoid-failed", choices=["on", "off"], default="on",
                   help="clutter mode: each request avoids (POST /grasp's avoid) the grasps that failed since the "
                        "round's last success, as a cell controller would; off: the ablation, the same spot may be "
                        "tried again")
    g.add_argument("--record", default=None, metavar="DIR",
                   help="write each trial as a recording DIR/<method>/trial<N>-<object>.mcap (frame, answer, plan, "
                        "status events; fsg.recording) and DIR/index.json; isolated trials, not --clutter")
    g.set_defaults(func=_grasp)


def register(sub) -> None:
    p = sub.add_parser("bench", help="benchmarks: closed-loop grasping, height, model and service latency")
    bs = p.add_subparsers(dest="bench_command", metavar="BENCH")
    _register_grasp(bs)

    r = bs.add_parser("report", help="merge grasp-bench JSON files of one seed into one Table I")
    r.add_argument("inputs", nargs="+", help="grasp_bench.json files")
    r.add_argument("--out", default="bench-results")
    r.set_defaults(func=lambda args: grasp_bench_merge(args))

    h = bs.add_parser("height", help="Table II: height prediction error at the top grasp")
    _common(h, "bench-results/height_bench.json")
    h.add_argument("--trials", type=int, default=FULL["height_trials"])
    h.add_argument("--objects", nargs="*", default=None)
    h.add_argument("--model", default="fsg")
    h.set_defaults(func=_height)

    m = bs.add_parser("model", help="inference time per model: torch eager, bf16, onnxruntime fp32, int8")
    _common(m, "bench-results/model_bench.json")
    m.add_argument("--model", action="append", dest="names", default=None)
    m.add_argument("--data", default=None, help="test split for the int8 accuracy check (e.g. data/test)")
    m.add_argument("--threads", type=int, default=2)
    m.add_argument("--repeats", type=int, default=FULL["model_repeats"])
    m.add_argument("--eval-scenes", type=int, default=100)
    m.add_argument("--ood-data", action="append", default=None, metavar="DIR",
                   help="an out-of-distribution split scored like --data (repeatable; e.g. data/ood/<suite>)")
    m.add_argument("--write-cards", action="store_true",
                   help="record the bf16 parity verdict in each card's 'runtime' key (keeps provider auto off "
                        "bf16 where it failed)")
    add_runtime_args(m, None, None)
    m.set_defaults(func=_model)

    s = bs.add_parser("serve", help="POST /grasp latency at concurrency 1, 2, 4, 8 vs the bare session")
    _common(s, "bench-results/serve_bench.json")
    s.add_argument("--requests", type=int, default=FULL["serve_requests"])
    s.add_argument("--model", default="fsg")
    s.add_argument("--threads", type=int, default=None,
                   help="the service's intra-op threads (0 = onnxruntime's default; default: the service's, "
                        "FSG_INTRA_OP_THREADS)")
    s.add_argument("--workers", type=int, default=None,
                   help="the service's worker threads (default: the service's, FSG_WORKERS)")
    s.add_argument("--processes", type=int, default=1, help="uvicorn worker processes of the service")
    s.add_argument("--data", default=None,
                   help="send the first --frames scenes of this dataset directory (default: a synthetic frame)")
    s.add_argument("--frames", type=int, default=10)
    s.add_argument("--upload", choices=["png", "npy"], default="png",
                   help="what the clients send: png (PNG rgb + 16-bit PNG depth, the default) or npy "
                        "(uncompressed .npy uint8 rgb + .npy uint16 depth in mm, the same pixels)")
    s.add_argument("--concurrency", type=int, nargs="+", default=None,
                   help="concurrency levels (default 1 2 4 8; with --transport zenoh 1 4 8)")
    s.add_argument("--transport", choices=["http", "zenoh"], default="http",
                   help="zenoh: grasp queries over Zenoh with 1 and 2 replicas, next to HTTP (serve_zenoh)")
    s.add_argument("--replicas", type=int, nargs="+", default=[1, 2], help="--transport zenoh: replica counts")
    add_runtime_args(s, "auto", "auto")
    s.set_defaults(func=_serve)

    from .soak_bench import FULL as SOAK

    k = bs.add_parser("soak", help="8 clients on POST /grasp for 60 s (errors, p99/p50, RSS growth), then 100 plans "
                                   "with duplicates, executor SIGKILLs and router restarts (each job ends once)")
    _common(k, "bench-results/soak_bench.json")
    k.add_argument("--model", default="fsg")
    k.add_argument("--duration", type=float, default=SOAK["duration_s"], help="HTTP soak seconds (0: skip it)")
    k.add_argument("--clients", type=int, default=SOAK["clients"], help="concurrent HTTP clients")
    k.add_argument("--plans", type=int, default=SOAK["plans"], help="plans of the fault soak (0: skip it)")
    k.add_argument("--executor-kills", type=int, default=SOAK["executor_kills"],
                   help="executor SIGKILLs while a job moves")
    k.add_argument("--router-restarts", type=int, default=SOAK["router_restarts"],
                   help="router SIGKILLs (and restarts) while a job moves")
    k.add_argument("--reduced", action="store_true", help="the make bench version (15 s, 12 plans, one of each fault)")
    k.set_defaults(func=_soak)

    a = bs.add_parser("all", help="every benchmark (use --reduced for the minutes-long version of make bench)")
    _common(a, "bench-results/<name>.json")
    a.add_argument("--reduced", action="store_true")
    a.add_argument("--data", default=None)
    a.set_defaults(func=_all)
    p.set_defaults(func=lambda args: p.print_help() or 2)


def _grasp(args) -> int:
    from . import grasp_bench

    methods = args.methods or list(grasp_bench.METHODS)
    if args.ablations:
        methods += [m for m in grasp_bench.ABLATIONS if m not in methods]
    sigma = getattr(args, "height_sigma", "on") == "on"  # off: the uncertainty ablation
    world, sensor = getattr(args, "world", "fixed"), getattr(args, "sensor", None)
    try:
        grasp_bench.bench_setup(world, sensor)
    except ValueError as exc:
        print(f"error: --world / --sensor: {exc}", file=sys.stderr)
        return 2
    sigma_k = getattr(args, "sigma_k", None)
    if sigma_k is not None and not (math.isfinite(sigma_k) and sigma_k >= 0):
        print(f"error: --sigma-k must be a finite number >= 0, got {sigma_k}", file=sys.stderr)
        return 2
    specs = None
    if getattr(args, "objects_file", None):
        from fsg.sim.user_objects import ObjectsFileError, load_objects_file

        if getattr(args, "clutter", 0):
            print("error: --objects-file runs isolated objects only, not --clutter", file=sys.stderr)
            return 2
        try:
            specs = load_objects_file(args.objects_file)
        except ObjectsFileError as exc:
            print(f"error: {exc}", file=sys.stderr)
            return 2
    if getattr(args, "clutter", 0) and getattr(args, "record", None):
        print("error: --record records isolated trials, not --clutter rounds", file=sys.stderr)
        return 2
    if getattr(args, "clutter", 0):
        from . import clutter

        clutter.run(methods, args.clutter, args.rounds, args.seed, args.max_failures, args.out,
                    args.json or str(Path(args.out) / "clutter_bench.json"), args.models, height_sigma=sigma,
                    sensor=sensor, world=world, sigma_k=sigma_k,
                    avoid_failed=getattr(args, "avoid_failed", "on") == "on")
        return 0
    grasp_bench.run(methods, args.trials, args.seed, args.objects, args.out, args.json, args.models, specs=specs,
                    height_sigma=sigma, sensor=sensor, world=world, record_dir=getattr(args, "record", None),
                    sigma_k=sigma_k)
    return 0


def grasp_bench_merge(args) -> int:
    from . import grasp_bench

    grasp_bench.merge(args.inputs, args.out)
    return 0


def _height(args) -> int:
    from . import height_bench

    height_bench.run(args.trials, args.seed, args.objects, args.out, args.json, args.models, args.model)
    return 0


def _model(args) -> int:
    from fsg.bench import model_bench

    names = args.names or ["fsg", "ggcnn2-rgbd", "ggcnn2-depth"]
    model_bench.run(names, args.models, args.data, args.threads, args.repeats, seed=args.seed,
                    json_path=args.json or str(Path(args.out) / "model_bench.json"),
                    eval_scenes=args.eval_scenes, work_dir=str(Path(args.out) / "int8"),
                    ood_dirs=args.ood_data, update_cards=args.write_cards, provider=args.provider,
                    precision=args.precision)
    return 0


def _serve(args) -> int:
    upload = getattr(args, "upload", "png")
    if getattr(args, "transport", "http") == "zenoh":
        from . import serve_zenoh

        if upload != "png":
            print("error: --upload applies to --transport http (Zenoh queries carry fsg.frames)", file=sys.stderr)
            return 2
        if any(n < 1 for n in args.replicas):
            print("error: --replicas must be >= 1", file=sys.stderr)
            return 2
        return int(serve_zenoh.main(json_path=args.json or str(Path(args.out) / "serve_zenoh_bench.json"),
                                    seed=args.seed, requests=args.requests, models_dir=args.models, model=args.model,
                                    threads=args.threads if args.threads is not None else 0,
                                    workers=args.workers if args.workers is not None else 1,
                                    concurrencies=args.concurrency or [1, 4, 8], replica_counts=args.replicas,
                                    provider=args.provider, precision=args.precision) or 0)
    from . import serve_bench

    return int(serve_bench.main(json_path=args.json or str(Path(args.out) / "serve_bench.json"),
                                seed=args.seed, requests=args.requests, models_dir=args.models,
                                model=args.model, threads=args.threads, workers=args.workers,
                                concurrencies=args.concurrency or [1, 2, 4, 8], provider=args.provider,
                                precision=args.precision, processes=args.processes, data=args.data,
                                frames=args.frames, upload=upload) or 0)


def _soak(args) -> int:
    from . import soak_bench

    cfg = dict(soak_bench.REDUCED) if getattr(args, "reduced", False) else {
        "duration_s": args.duration, "clients": args.clients, "plans": args.plans,
        "executor_kills": args.executor_kills, "router_restarts": args.router_restarts}
    bad = [f"--{k.replace('_', '-').removesuffix('-s')}: must be >= 0" for k, v in cfg.items() if v < 0]
    if cfg["clients"] < 1:
        bad.append("--clients: must be >= 1")
    if bad:
        print(f"error: {'; '.join(dict.fromkeys(bad))}", file=sys.stderr)
        return 2
    return soak_bench.main(models_dir=args.models, model=args.model, seed=args.seed, out=args.out,
                           json_path=args.json or str(Path(args.out) / "soak_bench.json"), **cfg)


def _ood(out: Path, models_dir: str, scenes: int) -> None:
    """The out-of-distribution suite (fsg.train.ood) for every model: ood_bench.json and .md."""
    from fsg.train.ood import evaluate_suites, format_suites, write_json

    paths = [p for p in (Path(models_dir) / f"{n}.onnx" for n in ("fsg", "ggcnn2-rgbd", "ggcnn2-depth")) if p.exists()]
    res = evaluate_suites(paths, scenes=scenes, suite_dir="data/ood", workers=2)
    table = format_suites(res)
    print(table)
    out.mkdir(parents=True, exist_ok=True)
    write_json(res, out / "ood_bench.json")
    (out / "ood_bench.md").write_text(f"OOD suite, {scenes} scenes per suite\n\n{table}\n")


def _all(args) -> int:
    from .soak_bench import FULL as SOAK_FULL

    cfg = REDUCED if args.reduced else FULL
    out = Path(args.out)
    ns = argparse.Namespace
    _model(ns(names=None, models=args.models, data=args.data, threads=2, repeats=cfg["model_repeats"],
              seed=args.seed, json=str(out / "model_bench.json"), out=args.out,
              eval_scenes=20 if args.reduced else 100, ood_data=None, write_cards=False, provider=None,
              precision=None))
    _serve(ns(json=str(out / "serve_bench.json"), seed=args.seed, requests=cfg["serve_requests"],
              models=args.models, out=args.out, model="fsg", threads=None, workers=None, concurrency=[1, 2, 4, 8],
              provider="auto", precision="auto", processes=1, data=None, frames=10, upload="png"))
    _ood(out, args.models, scenes=10 if args.reduced else 100)
    _soak(ns(reduced=args.reduced, models=args.models, model="fsg", seed=args.seed, out=args.out,
             json=str(out / "soak_bench.json"), duration=SOAK_FULL["duration_s"], clients=SOAK_FULL["clients"],
             plans=SOAK_FULL["plans"], executor_kills=SOAK_FULL["executor_kills"],
             router_restarts=SOAK_FULL["router_restarts"]))
    objects = None
    if args.reduced:
        from fsg.sim.objects import object_library

        objects = [s.shape_id for s in object_library("test")[:: max(1, 24 // cfg["objects"])]]
    _height(ns(trials=cfg["height_trials"], seed=args.seed, objects=objects, out=args.out,
               json=str(out / "height_bench.json"), models=args.models, model="fsg"))
    _grasp(ns(methods=None, ablations=not args.reduced, trials=cfg["trials"], seed=args.seed, objects=objects,
              out=args.out, json=str(out / "grasp_bench.json"), models=args.models))
    _grasp(ns(methods=["fsg"] if args.reduced else None, ablations=False, seed=args.seed, out=args.out,
              clutter=cfg["clutter_objects"], rounds=cfg["clutter_rounds"], max_failures=3,
              json=str(out / "clutter_bench.json"), models=args.models))
    return 0
