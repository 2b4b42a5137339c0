"""Training loop: MSE per output map, Adam, batch 32, 90/10 split, bf16 autocast on the CPU.

Samples (fsg.train.datasets.GraspSample, pre-processed crops held in memory) are augmented
online (fsg.train.augment: with probability `glass_erase_p` the glass erased from the depth, then
geometry, then colour, light, noise and depth disturbances unless `photometric` is off, then with
probability `rgb_drop_p` the colour image flattened), labels painted from the transformed rectangles (fsg.train.labels)
and normalised with the service's fsg.preprocess.normalise_input using the model card's input
spec. To save CPU time, training steps see a random `train_crop` x `train_crop` window (default
160 px, around a random grasp) of the normalised 300 x 300 input; the network is fully
convolutional, normalisation is computed over the whole 300 x 300 crop exactly as at inference,
and validation runs on the full 300 x 300 input. Deterministic for a seed (single process).
Checkpoints: OUT/best.pt (lowest validation loss), OUT/last.pt; OUT/history.json per epoch
(fsg.train.checkpoints); the settings: fsg.train.config.TrainConfig.

Loss: MSE per map (the height's only over samples with height labels, weighted by
`height_loss_weight`, over the whole map or, `height_loss_region` "grasps", over the labelled grasp
pixels only); a model with a height_logvar head adds `height_nll_weight` x the Gaussian NLL
0.5 * (logvar + r^2 / exp(logvar)) of the detached normalised height residual r, over the same
pixels and samples (the mean height learns exactly today's weighted MSE). The validation "total"
that picks best.pt and drives early stopping is the sum of the per-map MSE only.

Resumable: OUT/last.pt holds the whole training state after each epoch (model, Adam, epoch, best
validation loss and epoch, patience counter, the python / numpy / torch / trainer RNG states,
history); `train(..., resume=True)` continues from it and gives the same weights as a run that was
never cut. A run stops by `epochs` ("epoch_limit"), early stopping ("early_stopping") or the time cap
`max_minutes` of this invocation ("time_cap"); the reason is in the summary and in history.json.
"""

from __future__ import annotations

import json
import logging
import math
import time
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path

import numpy as np
import torch

from fsg.model import LOGVAR_MAX, LOGVAR_MIN, SPECS, build_model
from fsg.preprocess import normalise_input

from .allocator import keep_freed_memory
from .augment import AugmentConfig, augment, drop_rgb, erase_glass
from .checkpoints import (
    load_resume_state,
    recorded_bf16,
    rng_states,
    samples_fingerprint,
    save_atomic,
    set_rng_states,
    write_atomic,
)
from .config import GLASS_ERASE_HEIGHTS, RGB_NORMS, TrainConfig, epoch_lr, resolve_bf16
from .datasets import GraspSample
from .finetune import load_init_weights, parse_heads, trainable_parameters
from .labels import paint_labels, stack_labels
from .samples import split_indices

log = logging.getLogger(__name__)


def input_spec(model_name: str, rgb_norm: str = "mean") -> dict:
    """The model card "input" section for a model: channels and normalisation. rgb_norm
    (TrainConfig.rgb_norm): "mean" (GG-CNN's, one global mean) or "standardise" (per crop and
    channel, fsg.preprocess.normalise_input)."""
    from fsg.view import DEFAULT_GROUND_RESOLUTION_M

    if rgb_norm not in RGB_NORMS:
        raise ValueError(f"rgb_norm must be one of {sorted(RGB_NORMS)}, got {rgb_norm!r}")
    spec = SPECS[model_name]
    rgb_note = ("rgb/255 minus one global mean over the crop" if rgb_norm == "mean" else
                "rgb/255 minus each channel's mean over the crop, divided by one spread over the three "
                "channels (floored at 2/255)")
    return {"size": 300, "channels": list(spec.channels), "ground_resolution_m": DEFAULT_GROUND_RESOLUTION_M,
            "view": "metric view (fsg.view): the table rectified to the camera's table normal, "
                    "ground_resolution_m metres per pixel on the table",
            "normalisation": {"depth": "subtract_mean_clip", "depth_clip": 1.0, "rgb": RGB_NORMS[rgb_norm],
                              "note": "depth metres (filtered + inpainted) minus its mean over the crop, "
                                      f"clipped to [-1, 1]; {rgb_note}"}}


#: Heads learnt without a label map of their own.
UNLABELLED_HEADS = ("height_logvar",)
#: Where the height losses are averaged (TrainConfig.height_loss_region; map_losses).
HEIGHT_REGIONS = ("map", "grasps")


def label_heads(heads) -> tuple[str, ...]:
    """The heads with a label map, in order (the channels of the label stack)."""
    return tuple(h for h in heads if h not in UNLABELLED_HEADS)


def make_example(s: GraspSample, spec: dict, heads: tuple[str, ...], rng: np.random.Generator | None,
                 cfg: TrainConfig, crop: int | None = None) -> tuple[np.ndarray, np.ndarray, float]:
    """(input (C, S, S), labels (len(heads), S, S), height_weight) for one sample; rng=None: no augmentation."""
    rgb, depth, rects = s.rgb, s.depth, s.rects
    extra = [s.height_map_m] if s.height_map_m is not None else []
    erased = False
    if rng is not None and cfg.augment:
        if cfg.glass_erase_p > 0 and s.glass_mask is not None and rng.random() < cfg.glass_erase_p:
            see = rng if cfg.glass_erase_see_through > 0 and rng.random() < cfg.glass_erase_see_through else None
            depth, erased = erase_glass(depth, s.glass_mask, see_through_rng=see), True
        rgb, depth, rects, extra = augment(rng, rgb, depth, rects, extra,
                                           AugmentConfig(photometric=cfg.photometric))
        if cfg.rgb_drop_p > 0 and rgb is not None and "r" in spec["channels"] and rng.random() < cfg.rgb_drop_p:
            rgb = drop_rgb(rgb)
    maps = paint_labels(rects, depth.shape, heights_m=s.heights_m,
                        height_map_m=extra[0] if (extra and s.heights_m is None) else None,
                        width_scale_px=cfg.width_scale_px, height_scale_m=cfg.height_scale_m)
    x = normalise_input(rgb if "r" in spec["channels"] else None, depth, spec)
    y = stack_labels(maps, label_heads(heads))
    hw = 1.0 if (s.heights_m is not None or s.height_map_m is not None) else 0.0
    if erased and cfg.glass_erase_height == "skip":
        hw = 0.0
    if crop is not None and crop < depth.shape[0]:
        H, W = depth.shape
        if rects:  # centre on one grasp (a random one when augmenting), then jitter
            j = int(rng.integers(len(rects))) if rng is not None else 0
            c = np.asarray(rects[j].center)
        else:
            c = np.array([W / 2, H / 2])
        c = c + (rng.uniform(-crop / 4, crop / 4, 2) if rng is not None else 0)
        x0 = int(np.clip(round(c[0] - crop / 2), 0, W - crop))
        y0 = int(np.clip(round(c[1] - crop / 2), 0, H - crop))
        x, y = x[:, y0:y0 + crop, x0:x0 + crop], y[:, y0:y0 + crop, x0:x0 + crop]
    return np.ascontiguousarray(x), np.ascontiguousarray(y), hw


def map_losses(outputs, target: torch.Tensor, heads, height_weight: torch.Tensor,
               height_region: str = "map") -> dict[str, torch.Tensor]:
    """MSE per labelled map (float32; the height's only over samples with height labels, weights
    `height_weight`) and, with a height_logvar head, "height_nll": the Gaussian NLL
    0.5 * (logvar + r^2 / exp(logvar)) of the detached normalised height residual r, logvar clamped
    to [LOGVAR_MIN, LOGVAR_MAX] as in eval mode, over the same pixels and sample weights.
    height_region: "map" averages the height terms over every pixel (label 0 off the grasps, as the
    other maps); "grasps" over the labelled grasp pixels only (quality label > 0; a sample with none
    weighs 0), where h* is read."""
    if height_region not in HEIGHT_REGIONS:
        raise ValueError(f"height_region must be one of {HEIGHT_REGIONS}, got {height_region!r}")
    out = dict(zip(heads, outputs, strict=True))
    names = label_heads(heads)
    hw, mean_px = height_weight, (lambda e: e.mean(dim=(1, 2, 3)))
    if height_region == "grasps" and "height" in names:
        qi = names.index("quality")
        mask = (target[:, qi:qi + 1] > 0).float()
        n_px = mask.sum(dim=(1, 2, 3))
        hw = height_weight * (n_px > 0).float()
        mean_px = lambda e: (e * mask).sum(dim=(1, 2, 3)) / n_px.clamp(min=1.0)  # noqa: E731
    wsum = hw.sum().clamp(min=1.0)
    losses = {}
    for i, name in enumerate(names):
        err = (out[name].float() - target[:, i:i + 1]) ** 2
        if name == "height":
            losses[name] = (mean_px(err) * hw).sum() / wsum
            if "height_logvar" in out:
                lv = out["height_logvar"].float().clamp(LOGVAR_MIN, LOGVAR_MAX)
                nll = 0.5 * (lv + err.detach() * torch.exp(-lv))
                losses["height_nll"] = (mean_px(nll) * hw).sum() / wsum
        else:
            losses[name] = err.mean()
    return losses


def mse_total(losses: dict) -> float:
    """The selection loss: sum of the per-map MSE (the height NLL left out)."""
    return sum(v for k, v in losses.items() if k != "height_nll")


def loss_weight(name: str, cfg: TrainConfig) -> float:
    return {"height": cfg.height_loss_weight, "height_nll": cfg.height_nll_weight}.get(name, 1.0)


#: Memory layout of the network and its input batches in training and validation: NHWC ("channels
#: last"). oneDNN's convolutions run FSG's forward and backward pass about 1.6x faster in it than in
#: NCHW on a 2-core AVX2 CPU (batch 32 at 160 px, fp32); the same function, other float rounding.
#: Checkpoints hold the same values either way, and export (fsg.model.export) rebuilds an NCHW model.
TRAIN_MEMORY_FORMAT = torch.channels_last


def batches(samples, idx, cfg, spec, heads, rng, crop):
    """(inputs (B, C, S, S) in TRAIN_MEMORY_FORMAT, labels (B, len(label heads), S, S), height
    weights (B,)) for the samples idx in batches of cfg.batch_size; rng None: no augmentation."""
    for b in range(0, len(idx), cfg.batch_size):
        ex = [make_example(samples[i], spec, heads, rng, cfg, crop) for i in idx[b:b + cfg.batch_size]]
        x = torch.from_numpy(np.stack([e[0] for e in ex])).contiguous(memory_format=TRAIN_MEMORY_FORMAT)
        yield (x, torch.from_numpy(np.stack([e[1] for e in ex])),
               torch.tensor([e[2] for e in ex], dtype=torch.float32))


def evaluate_loss(model, samples, idx, cfg, spec) -> dict[str, float]:
    heads = model.output_names
    model.eval()
    tot, n = {}, 0
    with torch.no_grad(), torch.autocast("cpu", dtype=torch.bfloat16, enabled=resolve_bf16(cfg.bf16)):
        for x, y, hw in batches(samples, idx, cfg, spec, heads, None, None):
            ls = map_losses(model(x), y, heads, hw, cfg.height_loss_region)
            for k, v in ls.items():
                tot[k] = tot.get(k, 0.0) + float(v) * len(x)
            n += len(x)
    out = {k: v / max(n, 1) for k, v in tot.items()}
    out["total"] = mse_total(out)
    return out


def set_seed(seed: int) -> None:
    torch.manual_seed(seed)
    np.random.seed(seed % (2 ** 32))
    torch.use_deterministic_algorithms(True, warn_only=True)


@dataclass
class _Run:
    """One training run: what it trains (model, optimiser, the trainer's generator, the samples'
    fingerprint, OUT) and where it stands: the epochs' history, the best validation loss and its
    epoch, epochs without improvement, the first epoch of this invocation, the earlier sessions'
    wall time (s), this session's number, the wall time after the last epoch (s) and why it
    stopped (None while it runs)."""

    cfg: TrainConfig
    out: Path
    model: torch.nn.Module
    opt: torch.optim.Optimizer
    rng: np.random.Generator
    fingerprint: str
    history: list = field(default_factory=list)
    best: float = math.inf
    best_epoch: int = -1
    bad: int = 0
    start: int = 0
    done_s: float = 0.0
    session: int = 0
    elapsed_s: float = 0.0
    stop: str | None = None


def train(samples: list[GraspSample], cfg: TrainConfig, out_dir: str | Path, progress: bool = True,
          resume: bool = False) -> dict:
    """Train `cfg.model` on `samples`; returns a summary (history, best epoch, wall time, stop reason).

    resume: continue the run of OUT/last.pt (same settings and samples; `RESUMABLE_CHANGES` may
    differ, e.g. a larger `epochs`); `max_minutes` caps this invocation's time.
    """
    if not samples:
        raise ValueError("no training samples")
    if cfg.glass_erase_height not in GLASS_ERASE_HEIGHTS:
        raise ValueError(f"glass_erase_height must be one of {GLASS_ERASE_HEIGHTS}, got {cfg.glass_erase_height!r}")
    for name in ("glass_erase_p", "glass_erase_see_through", "rgb_drop_p"):
        if not 0.0 <= getattr(cfg, name) <= 1.0:
            raise ValueError(f"{name} must lie in [0, 1], got {getattr(cfg, name)}")
    if cfg.glass_erase_p > 0 and not any(getattr(s, "glass_mask", None) is not None for s in samples):
        log.warning("glass_erase_p=%s but no sample has a glass mask (a cache made before masks?): "
                    "nothing will be erased", cfg.glass_erase_p)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    if cfg.bf16 is None:  # auto: the resumed run's own choice, else what this CPU computes natively
        cfg = replace(cfg, bf16=resolve_bf16(None, recorded_bf16(out / "last.pt") if resume else None))
        if not cfg.bf16:
            log.info("%s: training in fp32 (this CPU has no native bf16, AMX or AVX-512 bf16, where bf16 "
                     "autocast is emulated and many times slower)", cfg.model)
    keep_freed_memory()  # no page faults on every step's activations (fsg.train.allocator)
    torch.set_num_threads(cfg.threads)
    set_seed(cfg.seed)
    model = build_model(cfg.model, cfg.doconv, cfg.filters)
    heads = parse_heads(cfg.train_heads, model.output_names)
    init = load_init_weights(model, cfg) if cfg.init_from else None
    model = model.to(memory_format=TRAIN_MEMORY_FORMAT)
    spec = input_spec(cfg.model, cfg.rgb_norm)
    opt = torch.optim.Adam(trainable_parameters(model, heads), lr=cfg.lr)
    tr_idx, va_idx = split_indices(len(samples), cfg.val_fraction, cfg.seed)
    run = _Run(cfg, out, model, opt, np.random.default_rng(cfg.seed), samples_fingerprint(samples))
    if resume:
        _resume(run)
    t0 = time.time()
    for epoch in range(run.start, cfg.epochs if run.stop is None else run.start):
        train_l = _train_epoch(run, epoch, samples, tr_idx, spec, progress)
        val_l = evaluate_loss(model, samples, va_idx, cfg, spec) if len(va_idx) else train_l
        improved = _book_epoch(run, epoch, train_l, val_l, time.time() - t0)
        _save_epoch(run, epoch, val_l["total"], improved)
        if run.stop is not None:
            break
    if run.stop is None:  # nothing left to run (a resumed run that had reached its epochs)
        run.stop = "epoch_limit"
    wall = (run.history[-1]["elapsed_s"] if run.history else 0.0)
    summary = {"model": cfg.model, "config": asdict(cfg), "epochs": len(run.history), "best_epoch": run.best_epoch,
               "best_val_loss": run.best, "stop_reason": run.stop, "wall_time_s": round(max(wall, run.done_s), 1),
               "session_wall_time_s": round(time.time() - t0, 1), "resumed_from_epoch": run.start if resume else None,
               "n_train": int(len(tr_idx)), "n_val": int(len(va_idx)), "history": run.history}
    if init is not None:
        summary["init_from"] = init
    write_atomic(json.dumps(summary, indent=1), out / "summary.json")
    return summary


def _resume(run: _Run) -> None:
    """Continue the run of OUT/last.pt: its weights, Adam state, generators and where it stood."""
    st = load_resume_state(run.out / "last.pt", run.cfg, run.fingerprint)
    run.model.load_state_dict(st["state_dict"])
    run.opt.load_state_dict(st["optimizer"])
    set_rng_states(st["rng"], run.rng)
    run.history, run.best, run.best_epoch, run.bad = st["history"], st["best_val_loss"], st["best_epoch"], st["bad_epochs"]
    run.start, run.done_s, run.session = st["epoch"], st["wall_time_s"], st["session"] + 1
    run.stop = "early_stopping" if st["stop_reason"] == "early_stopping" or run.bad >= run.cfg.patience else None
    log.info("%s resumed after epoch %d (best %d, %d epochs without improvement)", run.cfg.model, run.start,
             run.best_epoch, run.bad)


def _train_epoch(run: _Run, epoch: int, samples: list[GraspSample], tr_idx: np.ndarray, spec: dict,
                 progress: bool) -> dict[str, float]:
    """One epoch (0-based) over the training samples in a fresh random order at `epoch_lr`: the mean
    losses per map over its batches and their selection "total"."""
    from tqdm import tqdm

    cfg, model, opt = run.cfg, run.model, run.opt
    heads = model.output_names
    for group in opt.param_groups:
        group["lr"] = epoch_lr(cfg, epoch)
    model.train()
    order = run.rng.permutation(tr_idx)
    sums = {}
    nb = 0
    bar = tqdm(batches(samples, order, cfg, spec, heads, run.rng, cfg.train_crop),
               total=math.ceil(len(order) / cfg.batch_size), desc=f"{cfg.model} epoch {epoch + 1}/{cfg.epochs}",
               disable=not progress, leave=False)
    for x, y, hw in bar:
        with torch.autocast("cpu", dtype=torch.bfloat16, enabled=cfg.bf16):
            outputs = model(x)
        ls = map_losses(outputs, y, heads, hw, cfg.height_loss_region)
        loss = sum(v * loss_weight(k, cfg) for k, v in ls.items())
        opt.zero_grad(set_to_none=True)
        loss.backward()
        opt.step()
        nb += 1
        for k, v in ls.items():
            sums[k] = sums.get(k, 0.0) + float(v.detach())
        bar.set_postfix(loss=f"{float(loss.detach()):.4f}", q=f"{float(ls['quality'].detach()):.4f}")
    train_l = {k: v / max(nb, 1) for k, v in sums.items()}
    train_l["total"] = mse_total(train_l)
    return train_l


def _book_epoch(run: _Run, epoch: int, train_l: dict, val_l: dict, session_s: float) -> bool:
    """Enter epoch `epoch` (0-based) in the history with this session's time so far (s), keep the
    best validation loss and the patience count, and say why the run stops (early stopping, the
    epoch limit, the time cap; None: it goes on). True when the epoch is the best so far."""
    cfg = run.cfg
    run.elapsed_s = run.done_s + session_s
    entry = {"epoch": epoch + 1, "train": train_l, "val": val_l, "elapsed_s": round(run.elapsed_s, 1),
             "session": run.session}
    run.history.append(entry)
    log.info("%s epoch %d train %.5f val %.5f (%.0f s)", cfg.model, epoch + 1, train_l["total"],
             val_l["total"], run.elapsed_s)
    improved = val_l["total"] < run.best
    if improved:
        run.best, run.best_epoch, run.bad = val_l["total"], epoch + 1, 0
    else:
        run.bad += 1
    if run.bad >= cfg.patience:
        run.stop = "early_stopping"
        log.info("early stopping after epoch %d (best %d)", epoch + 1, run.best_epoch)
    elif epoch + 1 >= cfg.epochs:
        run.stop = "epoch_limit"
    elif cfg.max_minutes is not None and session_s > 60 * cfg.max_minutes:
        run.stop = "time_cap"
        log.info("time limit of %.1f min reached after epoch %d", cfg.max_minutes, epoch + 1)
    if run.stop is not None:
        entry["stopped"] = run.stop
    return improved


def _save_epoch(run: _Run, epoch: int, val_loss: float, improved: bool) -> None:
    """OUT/best.pt when the epoch improved, OUT/last.pt with the whole training state (what a resume
    needs), OUT/history.json."""
    ck = {"model_name": run.cfg.model, "state_dict": run.model.state_dict(), "epoch": epoch + 1,
          "config": asdict(run.cfg), "val_loss": val_loss}
    if improved:
        save_atomic(ck, run.out / "best.pt")
    ck["train_state"] = {"optimizer": run.opt.state_dict(), "epoch": epoch + 1, "best_val_loss": run.best,
                         "best_epoch": run.best_epoch, "bad_epochs": run.bad, "rng": rng_states(run.rng),
                         "history": run.history, "wall_time_s": run.elapsed_s, "session": run.session,
                         "stop_reason": run.stop, "samples_sha256": run.fingerprint}
    save_atomic(ck, run.out / "last.pt")
    write_atomic(json.dumps(run.history, indent=1), run.out / "history.json")
