"""Make one shipped model: train -> fold + export ONNX -> parity -> eval -> model card.

`fsg release --model NAME --train DIR --test DIR` writes models/NAME.onnx and models/NAME.json
(the card with the metrics of `fsg eval` on the unseen test split and, where OpenVINO runs, the
bf16 parity verdict in its `runtime` key, as `fsg bench model --write-cards`); runs/NAME/ keeps
checkpoints, history and the eval JSON. `--resume` continues an interrupted training run in
RUNS/NAME (its last.pt) before exporting; the card records why training stopped
(training.stop_reason: epoch_limit, early_stopping or time_cap).
"""

from __future__ import annotations

import json
import logging
import shlex
import sys
import time
from pathlib import Path

import numpy as np

log = logging.getLogger(__name__)


def data_info(train_dir: str | Path, test_dir: str | Path, n_train: int, n_test: int) -> dict:
    info = {"train_dir": str(train_dir), "test_dir": str(test_dir), "scenes": {"train": n_train, "test": n_test}}
    try:
        from fsg.sim import GENERATOR_VERSION

        info["generator_version"] = GENERATOR_VERSION
    except ImportError:  # pragma: no cover
        info["generator_version"] = None
    for split, d in (("train", train_dir), ("test", test_dir)):
        meta = _dataset_meta(d)
        if meta:
            info[f"{split}_seed"] = meta.get("seed")
            if meta.get("generator_version"):
                info["generator_version"] = meta["generator_version"]
    return info


def _dataset_meta(d) -> dict:
    for name in ("meta.json", "dataset.json", "manifest.json", "info.json"):
        p = Path(d) / name
        if p.exists():
            try:
                return json.loads(p.read_text())
            except ValueError:
                return {}
    return {}


def score_card(onnx_path: str | Path, card: dict, test_samples: list, threads: int = 2) -> dict:
    """Score the ONNX model `onnx_path` on the unseen test split (`fsg eval`, CPU fp32 on `threads`
    onnxruntime threads) into `card["metrics"]`, and where OpenVINO bf16 runs its parity verdict into
    `card["runtime"]` (a stale verdict is dropped); returns the metrics. The card is not written."""
    from fsg.bench.model_bench import check_bf16

    from .evaluate import evaluate_model

    metrics = evaluate_model(onnx_path, test_samples, card, threads=threads)
    card["metrics"] = {**metrics, "split": "test (unseen objects)"}
    card.pop("runtime", None)
    runtime = check_bf16(Path(onnx_path), card, {"test": test_samples}, {"test": metrics}, threads)
    if runtime is not None:  # the OpenVINO bf16 parity verdict that provider auto follows (fsg.ort_session)
        card["runtime"] = runtime
    return metrics


def release(cfg, train_dir, test_dir, models_dir="models", runs_dir="runs", train_cache=None, test_cache=None,
            command: str | None = None, skip_train: bool = False, resume: bool = False, threads: int = 2) -> dict:
    """Train `cfg` (a TrainConfig; or with skip_train reuse, with resume continue) RUNS/<cfg.model>, export,
    check, evaluate on `threads` onnxruntime threads, write the card."""
    import torch

    from fsg.digest import sha256_file
    from fsg.model.export import check_parity, export_onnx, load_checkpoint
    from fsg.preprocess import normalise_input

    from .cards import base_card, write_card
    from .checkpoints import record_command
    from .datasets import load_samples_cached
    from .evaluate import format_table
    from .trainer import input_spec, train

    command = command or " ".join(shlex.quote(a) for a in ["fsg", *sys.argv[1:]])
    name = cfg.model
    run = Path(runs_dir) / name
    t0 = time.time()
    if skip_train and not (run / "summary.json").exists():
        raise SystemExit(f"fsg release --skip-train: {run} has no summary.json (the training has not finished); "
                         "finish it with fsg train --resume, or release without --skip-train")
    if skip_train:  # re-export / re-evaluate a finished run
        summary = json.loads((run / "summary.json").read_text())
        n_train_scenes = summary["n_train"] + summary["n_val"]
        if summary.get("command"):
            command = summary["command"] + " && " + command
    else:
        train_samples = load_samples_cached(train_dir, "auto", None, train_cache)
        command = record_command(run, command, resume)
        summary = train(train_samples, cfg, run, resume=resume)
        summary["command"] = command
        (run / "summary.json").write_text(json.dumps(summary, indent=1))
        n_train_scenes = len(train_samples)
        del train_samples
    test_samples = load_samples_cached(test_dir, "auto", None, test_cache)  # after training: may arrive late
    model = load_checkpoint(run / "best.pt")
    onnx_path = Path(models_dir) / f"{name}.onnx"
    export_onnx(model, onnx_path)
    rgb_norm = summary["config"].get("rgb_norm", "mean")
    spec = input_spec(name, rgb_norm)
    rnd = np.random.default_rng(0).standard_normal((2, model.spec.in_channels, 300, 300)).astype(np.float32)
    real = np.stack([normalise_input(s.rgb if "r" in spec["channels"] else None, s.depth, spec)
                     for s in test_samples[:4]])
    par_r, par_x = check_parity(model, onnx_path, rnd), check_parity(model, onnx_path, real)
    card = base_card(name, doconv=model.spec.doconv, rgb_norm=rgb_norm, filters=model.spec.filters)  # the run's choices
    card["training"] = {
        "data": data_info(train_dir, test_dir, n_train_scenes, len(test_samples)),
        "hyperparameters": {k: v for k, v in summary["config"].items() if k != "model"},
        "loss": "sum of per-map MSE (height only where labelled)" + (
            "; height_logvar: Gaussian NLL of the detached height residual" if "height_logvar" in model.spec.heads
            else ""),
        "optimizer": "Adam", "autocast": "bf16 (CPU)" if summary["config"].get("bf16", True) else "fp32",
        "epochs": summary["epochs"], "best_epoch": summary["best_epoch"],
        "stop_reason": summary.get("stop_reason"),
        "best_val_loss": summary["best_val_loss"], "n_train": summary["n_train"], "n_val": summary["n_val"],
        "wall_time_s": summary["wall_time_s"], "torch_threads": summary["config"].get("threads", threads), "torch_version": torch.__version__,
        "command": command,
    }
    if summary.get("init_from"):  # a fine-tune: the checkpoint it started from (fsg.train.finetune)
        card["training"]["init_from"] = summary["init_from"]
    card["onnx_sha256"] = sha256_file(onnx_path)
    card["parity_max_abs"] = {"random": par_r, "real": par_x}
    write_card(card, onnx_path.with_suffix(".json"))
    metrics = score_card(onnx_path, card, test_samples, threads)
    card["command"] = command
    write_card(card, onnx_path.with_suffix(".json"))
    (run / "eval.json").write_text(json.dumps(metrics, indent=1) + "\n")
    print(format_table(name, metrics))
    log.info("%s released in %.0f s", name, time.time() - t0)
    return card


def _release(args) -> int:
    from .recipe_args import config_from_args

    release(config_from_args(args), args.train, args.test, args.models, args.runs, args.train_cache,
            args.test_cache, skip_train=args.skip_train, resume=args.resume, threads=args.threads)
    return 0


def register(subparsers) -> None:
    from .recipe_args import add_recipe_args

    p = subparsers.add_parser("release", help="train, export, evaluate a model and write its card into models/")
    p.add_argument("--model", required=True, choices=["fsg", "ggcnn2-rgbd", "ggcnn2-depth"])
    p.add_argument("--train", required=True)
    p.add_argument("--test", required=True)
    p.add_argument("--models", default="models")
    p.add_argument("--runs", default="runs")
    p.add_argument("--train-cache", default=None)
    p.add_argument("--test-cache", default=None)
    p.add_argument("--skip-train", action="store_true", help="reuse the finished run RUNS/NAME (best.pt, summary.json); an error while it has no summary.json")
    p.add_argument("--resume", action="store_true", help="continue the training run RUNS/NAME from its last.pt")
    add_recipe_args(p)  # the same training options as fsg train
    p.set_defaults(func=_release)
