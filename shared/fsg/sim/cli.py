"""`fsg data ...`: generate, preview and measure synthetic fuzzy-depth datasets.

    fsg data generate --out DIR --scenes N --split train|test|holdout --seed S
                      [--sensor fuzzy|ideal|stereo|mix] [--world fixed|random] [--clutter K]
                      [--camera-height M] [--tilt DEG] [--table KIND] [--objects-file FILE]
                      [--shard-size 50] [--workers 1]
    fsg data preview DIR --out PNG [--scenes 8]
    fsg data stats DIR [--json PATH] [--max-scenes N]

Heavy imports (pybullet, cv2) happen inside the handlers.
"""

from __future__ import annotations

import json
import sys


def _generate(args) -> int:
    from .dataset import generate
    from .dataset_files import DatasetError

    try:
        overrides = {k: v for k, v in (("height_m", args.camera_height), ("tilt_deg", args.tilt),
                                       ("table", args.table)) if v is not None}
        if overrides and args.world == "random":
            raise DatasetError("--camera-height, --tilt and --table change the fixed world; the random world draws them")
        r = generate(args.out, args.scenes, split=args.split, seed=args.seed, sensor=args.sensor,
                     clutter=args.clutter, shard_size=args.shard_size, workers=args.workers,
                     compress=not args.no_compress, progress=not args.quiet, world=args.world,
                     overrides=overrides or None, objects_file=args.objects_file)
    except DatasetError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    print(f"{r['generated']} scenes generated ({r['skipped']} already there) in {r['seconds']:.1f} s: "
          f"{r['scenes_per_s']:.2f} scenes/s -> {r['out']}")
    return 0


def _preview(args) -> int:
    from .dataset_files import DatasetError
    from .preview import contact_sheet

    try:
        path = contact_sheet(args.dir, args.out, n_scenes=args.scenes, start=args.start)
    except DatasetError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    print(f"wrote {path}")
    return 0


def _stats(args) -> int:
    from .dataset_files import DatasetError
    from .stats import dataset_stats, format_stats

    try:
        st = dataset_stats(args.dir, max_scenes=args.max_scenes)
    except DatasetError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    print(format_stats(st))
    if args.json:
        with open(args.json, "w") as f:
            json.dump(st, f, indent=1)
        print(f"wrote {args.json}")
    return 0


def _positive(v: str) -> int:
    import argparse

    try:
        n = int(v)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a positive integer, got {v!r}") from None
    if n <= 0:
        raise argparse.ArgumentTypeError(f"expected a positive integer, got {n}")
    return n


def register(subparsers) -> None:
    p = subparsers.add_parser("data", help="synthetic fuzzy-depth datasets (generate / preview / stats)")
    sub = p.add_subparsers(dest="data_command", metavar="DATA_COMMAND")
    p.set_defaults(func=lambda a: (p.print_help(), 2)[1])

    g = sub.add_parser("generate", help="render, label and write a dataset (resumable, deterministic)")
    g.add_argument("--out", required=True, help="output directory")
    g.add_argument("--scenes", type=_positive, required=True, help="number of scenes")
    g.add_argument("--split", choices=("train", "test", "holdout"), default="train",
                   help="object split: train, test (unseen objects of trained families), holdout (families never trained on)")
    g.add_argument("--seed", type=int, default=0, help="dataset seed (scene i uses (seed, i))")
    g.add_argument("--sensor", choices=("fuzzy", "ideal", "stereo", "mix"), default="fuzzy",
                   help="fuzzy: D435-like depth artefacts (parametric); ideal: true depth (same RGB); "
                        "stereo: rendered IR dot-pattern pair + OpenCV SGBM (physically based, slower); "
                        "mix: per scene 40%% stereo, else the parametric model with drawn parameters (--world random)")
    g.add_argument("--world", choices=("fixed", "random"), default="fixed",
                   help="fixed: the layout's camera (1.0 m, straight down, D435) and light; random: camera, "
                        "intrinsics, tilt, light, table and sensor drawn per scene (fsg.sim.randomise)")
    g.add_argument("--camera-height", type=float, default=None, help="fixed world: camera height above the table (m)")
    g.add_argument("--tilt", type=float, default=None, help="fixed world: camera tilt off the vertical (deg)")
    g.add_argument("--table", default=None, help="fixed world: table kind (grey, white, black, wood, green_mat, "
                                                 "red_checker = never in the random world)")
    g.add_argument("--objects-file", default=None, help="YAML/JSON list of user objects instead of the split's")
    g.add_argument("--clutter", type=_positive, default=1, help="up to K objects per scene (1 = isolated)")
    g.add_argument("--shard-size", type=_positive, default=50, help="scenes per shard")
    g.add_argument("--workers", type=_positive, default=1, help="worker processes")
    g.add_argument("--no-compress", action="store_true", help="write uncompressed npz (faster, 3x larger)")
    g.add_argument("--quiet", action="store_true", help="no progress bar")
    g.set_defaults(func=_generate)

    v = sub.add_parser("preview", help="PNG contact sheet: RGB | fuzzy depth | ideal depth | labels")
    v.add_argument("dir", help="dataset directory")
    v.add_argument("--out", required=True, help="PNG path")
    v.add_argument("--scenes", type=_positive, default=8, help="number of scenes (rows)")
    v.add_argument("--start", type=int, default=0, help="first scene index")
    v.set_defaults(func=_preview)

    s = sub.add_parser("stats", help="sensor-model fidelity per material class and depth-only baseline")
    s.add_argument("dir", help="dataset directory")
    s.add_argument("--json", help="also write the statistics as JSON here")
    s.add_argument("--max-scenes", type=_positive, default=None, help="only the first N scenes")
    s.set_defaults(func=_stats)
