"""`fsg data ...`: generate, preview and measure synthetic fuzzy-depth datasets.

    fsg data generate --out DIR --scenes N --split train|test --seed S [--sensor fuzzy|ideal|stereo]
                      [--clutter K] [--shard-size 50] [--workers 1]
    fsg data preview DIR --out PNG [--scenes 8]
    fsg data stats DIR [--json PATH] [--max-scenes N]

Heavy imports (pybullet, cv2) happen inside the handlers.
"""

from __future__ import annotations

import json
import sys


def _generate(args) -> int:
    from .dataset import DatasetError, generate

    try:
        r = generate(args.out, args.scenes, split=args.split, seed=args.seed, sensor=args.sensor,
                     clutter=args.clutter, shard_size=args.shard_size, workers=args.workers,
                     compress=not args.no_compress, progress=not args.quiet)
    except DatasetError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    print(f"{r['generated']} scenes generated ({r['skipped']} already there) in {r['seconds']:.1f} s: "
          f"{r['scenes_per_s']:.2f} scenes/s -> {r['out']}")
    return 0


def _preview(args) -> int:
    from .dataset import DatasetError
    from .preview import contact_sheet

    try:
        path = contact_sheet(args.dir, args.out, n_scenes=args.scenes, start=args.start)
    except DatasetError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    print(f"wrote {path}")
    return 0


def _stats(args) -> int:
    from .dataset import DatasetError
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
    g.add_argument("--split", choices=("train", "test"), default="train", help="object split")
    g.add_argument("--seed", type=int, default=0, help="dataset seed (scene i uses (seed, i))")
    g.add_argument("--sensor", choices=("fuzzy", "ideal", "stereo"), default="fuzzy",
                   help="fuzzy: D435-like depth artefacts (parametric); ideal: true depth (same RGB); "
                        "stereo: rendered IR dot-pattern pair + OpenCV SGBM (physically based, slower)")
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
