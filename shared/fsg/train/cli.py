"""`fsg train`, `fsg eval`, `fsg export`, `fsg card` sub-commands (torch imported in handlers)."""

from __future__ import annotations

import json
import logging
import sys
from pathlib import Path

from fsg.ort_session import add_runtime_args

from .recipe_args import add_recipe_args

log = logging.getLogger(__name__)
MODEL_CHOICES = ("fsg", "ggcnn2-rgbd", "ggcnn2-depth")


def _train(args) -> int:
    from .checkpoints import record_command
    from .datasets import load_samples_cached
    from .recipe_args import config_from_args
    from .trainer import train

    try:
        cfg = config_from_args(args)
    except ValueError as exc:  # e.g. --filters that are not four channel counts
        print(f"error: {exc}", file=sys.stderr)
        return 2
    samples = load_samples_cached(args.data, args.format, args.limit, args.cache)
    import shlex

    cmd = " ".join(shlex.quote(a) for a in ["fsg", *sys.argv[1:]])
    cmd = record_command(args.out, cmd, args.resume)  # every session of a resumed run, a killed one too
    summary = train(samples, cfg, args.out, resume=args.resume)
    summary["command"] = cmd
    (Path(args.out) / "summary.json").write_text(json.dumps(summary, indent=1))
    print(json.dumps({k: v for k, v in summary.items() if k != "history"}, indent=1))
    return 0


def _export(args) -> int:
    import numpy as np

    from fsg.digest import sha256_file
    from fsg.model.export import check_parity, export_onnx, load_checkpoint

    model = load_checkpoint(args.checkpoint)
    path = export_onnx(model, args.out)
    rng = np.random.default_rng(0)
    x = rng.standard_normal((2, model.spec.in_channels, 300, 300)).astype(np.float32)
    diffs = check_parity(model, path, x)
    if args.data:
        from fsg.preprocess import normalise_input

        from .checkpoints import recorded_config
        from .datasets import load_samples_cached
        from .trainer import input_spec

        spec = input_spec(model.spec.name, recorded_config(args.checkpoint).get("rgb_norm", "mean"))
        samples = load_samples_cached(args.data, "auto", 4, None)
        real = np.stack([normalise_input(s.rgb if "r" in spec["channels"] else None, s.depth, spec)
                         for s in samples])
        diffs_real = check_parity(model, path, real)
        diffs = {k: max(v, diffs_real[k]) for k, v in diffs.items()}
    print(json.dumps({"onnx": str(path), "sha256": sha256_file(path), "parity_max_abs": diffs}, indent=1))
    return 0


def _eval(args) -> int:
    from .datasets import load_samples_cached
    from .evaluate import erase_glass_samples, evaluate_model, format_table, load_card

    if args.erase_glass and args.write_cards:
        print("error: --erase-glass is a probe: its figures are not written into the cards (drop --write-cards)",
              file=sys.stderr)
        return 2
    if args.suite and args.height_plot:
        print("error: --height-plot draws one evaluation: give it with --data, not --suite", file=sys.stderr)
        return 2
    if args.suite:
        from .ood import OOD_SUITES, evaluate_suites, format_suites, write_json

        names = list(OOD_SUITES) if args.suite == "ood" else args.suite.split(",")
        unknown = [n for n in names if n not in OOD_SUITES]
        if unknown:
            print(f"error: --suite: unknown suite(s) {unknown}; 'ood' or a comma list of {sorted(OOD_SUITES)}",
                  file=sys.stderr)
            return 2
        res = evaluate_suites(args.model, names, args.suite_dir, args.scenes, threads=args.threads,
                              workers=args.workers, erase_glass=args.erase_glass)
        print(format_suites(res))
        if args.json:
            write_json(res, args.json)
        if args.write_cards:
            from .ood import write_cards

            for c in write_cards(res, args.model, args.scenes):
                print(f"wrote metrics_ood into {c}")
        return 0
    if args.data is None:
        print("error: --data DIR (a dataset) or --suite ood is required", file=sys.stderr)
        return 2
    if len(args.model) != 1:
        print("error: --data evaluates one --model (several models: --suite)", file=sys.stderr)
        return 2
    args.model = args.model[0]

    from fsg.view import card_resolution

    card = load_card(args.model, args.card)
    if args.part != "all" and args.limit is not None:
        print("error: --part rebuilds the training run's split of the whole dataset: drop --limit", file=sys.stderr)
        return 2
    labels = None
    if args.by:
        from fsg.sim.dataset_reader import scene_draw_labels

        try:
            labels = scene_draw_labels(args.data, args.by)
        except Exception as e:  # not a generated dataset (Cornell, Jacquard) or unreadable shards
            print(f"error: --by {args.by}: {e}", file=sys.stderr)
            return 2
    samples = load_samples_cached(args.data, args.format, args.limit, args.cache,
                                  resolution_m=card_resolution(card.get("input")))
    if args.part != "all":
        from .evaluate import card_training_split
        from .samples import split_indices

        try:
            split = card_training_split(card)
        except ValueError as e:
            print(f"error: --part: {e}", file=sys.stderr)
            return 2
        if split["train_dir"] and Path(split["train_dir"]).name != Path(args.data).name:
            print(f"note: --part: the card's run trained on {split['train_dir']}, not {args.data}", file=sys.stderr)
        tr, va = split_indices(len(samples), split["val_fraction"], split["seed"])
        samples = [samples[i] for i in (tr if args.part == "train" else va)]
        print(f"--part {args.part}: {len(samples)} scenes (validation fraction {split['val_fraction']}, "
              f"seed {split['seed']})")
    if args.erase_glass:
        samples = erase_glass_samples(samples)
    scenes = []
    metrics = evaluate_model(args.model, samples, card, threads=args.threads, provider=args.provider,
                             precision=args.precision, scenes=scenes)
    if args.erase_glass:
        metrics["glass_erased"] = True
    name = card.get("name", Path(args.model).stem)
    print(format_table(name, metrics))
    if labels is not None:
        from .evaluate import summarise_by

        metrics["by"] = {"field": args.by, "groups": summarise_by(scenes, labels)}
        for value, m in metrics["by"]["groups"].items():
            print(f"\n{args.by} = {value}\n" + format_table(name, m).split("\n", 1)[1])
    if args.json:
        Path(args.json).parent.mkdir(parents=True, exist_ok=True)
        Path(args.json).write_text(json.dumps(metrics, indent=1) + "\n")
    if args.height_plot:
        from .height_plot import plot_height_fit

        try:
            print(f"wrote {plot_height_fit(scenes, args.height_plot, f'{name} ({args.model}) on {args.data}')}")
        except ValueError as e:
            print(f"error: --height-plot: {e}", file=sys.stderr)
            return 2
    return 0


def _data_args(p, required=True):
    p.add_argument("--data", required=required, help="dataset directory (fsg sim, Cornell or Jacquard layout)")
    p.add_argument("--format", default="auto", choices=["auto", "synthetic", "cornell", "jacquard"])
    p.add_argument("--limit", type=int, default=None, help="use only the first N scenes")
    p.add_argument("--cache", default=None, help="pickle of the pre-processed crops (made if missing)")


def register(subparsers) -> None:
    from fsg.sim.dataset_reader import DRAW_LABEL_FIELDS

    p = subparsers.add_parser("train", help="train a grasp network (fsg, ggcnn2-rgbd, ggcnn2-depth)")
    p.add_argument("--model", required=True, choices=MODEL_CHOICES)
    _data_args(p)
    p.add_argument("--out", required=True, help="output directory (checkpoints, history)")
    add_recipe_args(p)
    p.add_argument("--resume", action="store_true",
                   help="continue the run in OUT from OUT/last.pt (same settings; --epochs, --max-minutes, "
                        "--threads, --patience may change)")
    p.set_defaults(func=_train)

    p = subparsers.add_parser("export", help="fold DO-Conv, export a checkpoint to ONNX, check parity")
    p.add_argument("--checkpoint", required=True)
    p.add_argument("--out", required=True, help="ONNX path")
    p.add_argument("--data", default=None, help="also check parity on a few real inputs of this dataset")
    p.set_defaults(func=_export)

    p = subparsers.add_parser("eval", help="grasp accuracy / height MAE of an ONNX model on a test split "
                                           "or on the out-of-distribution suite")
    p.add_argument("--model", required=True, nargs="+",
                   help="ONNX file(s) (each card <same name>.json is read if present); several with --suite")
    p.add_argument("--card", default=None)
    _data_args(p, required=False)
    p.add_argument("--suite", default=None,
                   help="'ood': every out-of-distribution suite (fsg.train.ood), or a comma list of suite names; "
                        "generated under --suite-dir when missing")
    p.add_argument("--suite-dir", default="data/ood", help="where the suites' datasets live")
    p.add_argument("--scenes", type=int, default=100, help="scenes per suite")
    p.add_argument("--workers", type=int, default=1, help="generator processes for missing suites")
    p.add_argument("--write-cards", action="store_true", help="--suite: store the figures in each model's card")
    p.add_argument("--erase-glass", action="store_true",
                   help="a probe: score with the glass erased from the depth (inpainted from the table, as "
                        "fsg train --glass-erase does): how much the network finds glass by its colour alone")
    p.add_argument("--by", default=None, choices=DRAW_LABEL_FIELDS,
                   help="--data (a generated dataset): also score each value of this scene draw field apart "
                        "(fsg.sim.dataset_reader.scene_draw_labels), e.g. the stereo and the parametric scenes of "
                        "a --sensor mix set")
    p.add_argument("--part", default="all", choices=("all", "train", "val"),
                   help="--data: score only the scenes the card's training run trained on (train) or held out "
                        "(val), its split rebuilt from the card; train against val tells under- from overfitting")
    p.add_argument("--json", default=None, help="write the metrics here")
    p.add_argument("--height-plot", default=None, metavar="PNG",
                   help="--data: draw the top grasp's height against its label per class (fsg.train.height_plot)")
    p.add_argument("--threads", type=int, default=2, help="onnxruntime intra-op threads")
    add_runtime_args(p, "cpu", "fp32")  # default: the reference the cards' metrics were measured on
    p.set_defaults(func=_eval)

    p = subparsers.add_parser("compose", help="one FSG ONNX model from the grasp maps of one network and the "
                                              "height maps of another (fsg.train.compose)")
    p.add_argument("--grasp", required=True, help="ONNX of the network whose quality / angle / width maps are kept")
    p.add_argument("--height", required=True, help="ONNX of the network whose height and height_logvar maps are kept")
    p.add_argument("--out", required=True, help="the composite's ONNX path (its card beside it)")
    p.add_argument("--data", default=None, help="check parity on the first --parity-scenes scenes of this dataset")
    p.add_argument("--parity-scenes", type=int, default=4)
    p.add_argument("--test", default=None, metavar="DIR",
                   help="score the composite on this unseen test split into its card's metrics, as fsg release does")
    p.add_argument("--test-cache", default=None, help="--test: its pre-processed cache (pickle)")
    p.add_argument("--threads", type=int, default=2, help="--test: onnxruntime intra-op threads")
    p.set_defaults(func=_compose)

    _register_release(subparsers)


def _compose(args) -> int:
    import shlex
    from pathlib import Path

    from .compose import ComposeError, compose, composite_parity

    parts = ["fsg", "compose", "--grasp", args.grasp, "--height", args.height, "--out", args.out]
    if args.data:
        parts += ["--data", args.data, "--parity-scenes", str(args.parity_scenes)]
    if args.test:
        parts += ["--test", args.test, "--threads", str(args.threads)]
    command = " ".join(shlex.quote(a) for a in parts)
    try:
        card = compose(args.grasp, args.height, args.out, command=command)
    except ComposeError as exc:
        print(f"fsg compose: {exc}", file=sys.stderr)
        return 2
    print(f"wrote {args.out} and its card ({card['onnx_sha256'][:12]})")
    if not (args.data or args.test):
        return 0
    from fsg.view import card_resolution

    from .cards import write_card

    resolution = card_resolution(card["input"])
    if args.data:
        from .datasets import load_samples

        samples = load_samples(args.data, limit=args.parity_scenes, progress=False, resolution_m=resolution)
        worst = composite_parity(args.out, args.grasp, args.height, [(s.rgb, s.depth) for s in samples])
        card["parity_max_abs"] = {"sources_real": worst}
        print(f"parity against the two sources on {len(samples)} scenes: max |diff| {worst:.2e}")
    if args.test:
        from .datasets import load_samples_cached
        from .evaluate import format_table
        from .release import score_card

        samples = load_samples_cached(args.test, "auto", None, args.test_cache, resolution_m=resolution)
        metrics = score_card(args.out, card, samples, args.threads)
        print(format_table(card.get("name", "fsg"), metrics))
    write_card(card, Path(args.out).with_suffix(".json"))  # once, with what the checks added
    return 0


def _register_release(subparsers) -> None:
    from .release import register as reg

    reg(subparsers)
