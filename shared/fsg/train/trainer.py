"""Training loop: MSE per output map, Adam, batch 32, 90/10 split, bf16 autocast on the CPU.

Samples (fsg.train.datasets.GraspSample, pre-processed crops held in memory) are augmented
online (fsg.train.augment: geometry, then colour, light, noise and depth disturbances unless
`photometric` is off), labels painted from the transformed rectangles (fsg.train.labels)
and normalised with the service's fsg.preprocess.normalise_input using the model card's input
spec. To save CPU time, training steps see a random `train_crop` x `train_crop` window (default
160 px, around a random grasp) of the normalised 300 x 300 input; the network is fully
convolutional, normalisation is computed over the whole 300 x 300 crop exactly as at inference,
and validation runs on the full 300 x 300 input. Deterministic for a seed (single process).
Checkpoints: OUT/best.pt (lowest validation loss), OUT/last.pt; OUT/history.json per epoch.

Loss: MSE per map (the height's only over samples with height labels, weighted by
`height_loss_weight`); a model with a height_logvar head adds `height_nll_weight` x the Gaussian NLL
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

import hashlib
import json
import logging
import math
import os
import random
import time
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np
import torch

from fsg.model import HEIGHT_SCALE_M, LOGVAR_MAX, LOGVAR_MIN, SPECS, WIDTH_SCALE_PX, build_model
from fsg.preprocess import normalise_input

from .augment import AugmentConfig, augment
from .datasets import GraspSample
from .labels import paint_labels, stack_labels

log = logging.getLogger(__name__)


def epoch_lr(cfg, epoch: int) -> float:
    """Learning rate of (0-based) `epoch`: constant, or cosine-annealed from cfg.lr to
    cfg.lr * cfg.lr_min_fraction at the last epoch (a function of the epoch: resumes exactly)."""
    if cfg.lr_schedule == "constant":
        return cfg.lr
    if cfg.lr_schedule != "cosine":
        raise ValueError(f"lr_schedule must be 'constant' or 'cosine', got {cfg.lr_schedule!r}")
    lo = cfg.lr * cfg.lr_min_fraction
    t = epoch / max(1, cfg.epochs - 1)
    return lo + 0.5 * (cfg.lr - lo) * (1.0 + math.cos(math.pi * t))


def input_spec(model_name: str) -> dict:
    """The model card "input" section for a model: channels and GG-CNN normalisation."""
    from fsg.view import DEFAULT_GROUND_RESOLUTION_M

    spec = SPECS[model_name]
    return {"size": 300, "channels": list(spec.channels), "ground_resolution_m": DEFAULT_GROUND_RESOLUTION_M,
            "view": "metric view (fsg.view): the table rectified to the camera's table normal, "
                    "ground_resolution_m metres per pixel on the table",
            "normalisation": {"depth": "subtract_mean_clip", "depth_clip": 1.0,
                              "rgb": "scale_1_255_subtract_mean",
                              "note": "depth metres (filtered + inpainted) minus its mean over the crop, "
                                      "clipped to [-1, 1]; rgb/255 minus one global mean over the crop"}}


@dataclass
class TrainConfig:
    model: str = "fsg"
    epochs: int = 30
    batch_size: int = 32
    lr: float = 3e-3
    doconv: bool | None = None  # None: the model's own choice (FSG: DO-Conv); False: plain convolutions
    lr_schedule: str = "constant"  # "cosine": lr -> lr * lr_min_fraction over `epochs` (per epoch)
    lr_min_fraction: float = 0.05
    seed: int = 0
    val_fraction: float = 0.1
    patience: int = 6
    train_crop: int = 160
    threads: int = 2
    bf16: bool = True
    augment: bool = True
    photometric: bool = True  # colour / light / noise / depth-disturbance step of the augmentation
    max_minutes: float | None = None
    width_scale_px: float = WIDTH_SCALE_PX
    height_scale_m: float = HEIGHT_SCALE_M
    height_loss_weight: float = 1.0  # 1 = plain sum of per-map MSE (paper); >1 trains the H head harder
    height_nll_weight: float = 1.0  # weight of the height_logvar head's Gaussian NLL (fsg)


#: TrainConfig fields a resumed run may change (they do not alter the epochs already run).
RESUMABLE_CHANGES = ("epochs", "max_minutes", "threads", "patience")
#: Why a run stopped (summary "stop_reason", history "stopped").
STOP_REASONS = ("epoch_limit", "early_stopping", "time_cap")
#: Heads learnt without a label map of their own.
UNLABELLED_HEADS = ("height_logvar",)


def label_heads(heads) -> tuple[str, ...]:
    """The heads with a label map, in order (the channels of the label stack)."""
    return tuple(h for h in heads if h not in UNLABELLED_HEADS)


def make_example(s: GraspSample, spec: dict, heads: tuple[str, ...], rng: np.random.Generator | None,
                 cfg: TrainConfig, crop: int | None = None) -> tuple[np.ndarray, np.ndarray, float]:
    """(input (C, S, S), labels (len(heads), S, S), height_weight) for one sample; rng=None: no augmentation."""
    rgb, depth, rects = s.rgb, s.depth, s.rects
    extra = [s.height_map_m] if s.height_map_m is not None else []
    if rng is not None and cfg.augment:
        rgb, depth, rects, extra = augment(rng, rgb, depth, rects, extra,
                                           AugmentConfig(photometric=cfg.photometric))
    maps = paint_labels(rects, depth.shape, heights_m=s.heights_m,
                        height_map_m=extra[0] if (extra and s.heights_m is None) else None,
                        width_scale_px=cfg.width_scale_px, height_scale_m=cfg.height_scale_m)
    x = normalise_input(rgb if "r" in spec["channels"] else None, depth, spec)
    y = stack_labels(maps, label_heads(heads))
    hw = 1.0 if (s.heights_m is not None or s.height_map_m is not None) else 0.0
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


def map_losses(outputs, target: torch.Tensor, heads, height_weight: torch.Tensor) -> dict[str, torch.Tensor]:
    """MSE per labelled map (float32; the height's only over samples with height labels, weights
    `height_weight`) and, with a height_logvar head, "height_nll": the Gaussian NLL
    0.5 * (logvar + r^2 / exp(logvar)) of the detached normalised height residual r, logvar clamped
    to [LOGVAR_MIN, LOGVAR_MAX] as in eval mode, over the same pixels and sample weights."""
    out = dict(zip(heads, outputs, strict=True))
    wsum = height_weight.sum().clamp(min=1.0)
    losses = {}
    for i, name in enumerate(label_heads(heads)):
        err = (out[name].float() - target[:, i:i + 1]) ** 2
        if name == "height":
            losses[name] = (err.mean(dim=(1, 2, 3)) * height_weight).sum() / wsum
            if "height_logvar" in out:
                lv = out["height_logvar"].float().clamp(LOGVAR_MIN, LOGVAR_MAX)
                nll = 0.5 * (lv + err.detach() * torch.exp(-lv))
                losses["height_nll"] = (nll.mean(dim=(1, 2, 3)) * height_weight).sum() / wsum
        else:
            losses[name] = err.mean()
    return losses


def mse_total(losses: dict) -> float:
    """The selection loss: sum of the per-map MSE (the height NLL left out)."""
    return sum(v for k, v in losses.items() if k != "height_nll")


def loss_weight(name: str, cfg: TrainConfig) -> float:
    return {"height": cfg.height_loss_weight, "height_nll": cfg.height_nll_weight}.get(name, 1.0)


def split_indices(n: int, val_fraction: float, seed: int) -> tuple[np.ndarray, np.ndarray]:
    perm = np.random.default_rng(seed).permutation(n)
    n_val = max(1, int(round(n * val_fraction))) if n > 1 and val_fraction > 0 else 0
    return np.sort(perm[n_val:]), np.sort(perm[:n_val])


def batches(samples, idx, cfg, spec, heads, rng, crop):
    for b in range(0, len(idx), cfg.batch_size):
        ex = [make_example(samples[i], spec, heads, rng, cfg, crop) for i in idx[b:b + cfg.batch_size]]
        yield (torch.from_numpy(np.stack([e[0] for e in ex])), torch.from_numpy(np.stack([e[1] for e in ex])),
               torch.tensor([e[2] for e in ex], dtype=torch.float32))


def evaluate_loss(model, samples, idx, cfg, spec) -> dict[str, float]:
    heads = model.output_names
    model.eval()
    tot, n = {}, 0
    with torch.no_grad(), torch.autocast("cpu", dtype=torch.bfloat16, enabled=cfg.bf16):
        for x, y, hw in batches(samples, idx, cfg, spec, heads, None, None):
            ls = map_losses(model(x), y, heads, hw)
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


def samples_fingerprint(samples: list[GraspSample]) -> str:
    """sha256 over the scene ids and grasp counts: a resumed run must see the same samples."""
    h = hashlib.sha256()
    for smp in samples:
        h.update(f"{smp.scene_id}/{len(smp.rects)};".encode())
    return h.hexdigest()


def _save_atomic(obj, path: Path) -> None:
    """torch.save via a temporary file: a run killed while saving keeps the previous checkpoint."""
    tmp = path.with_name(path.name + ".tmp")
    torch.save(obj, tmp)
    os.replace(tmp, path)


def _write_atomic(text: str, path: Path) -> None:
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(text)
    os.replace(tmp, path)


def _rng_states(rng: np.random.Generator) -> dict:
    return {"python": random.getstate(), "numpy": np.random.get_state(), "torch": torch.get_rng_state(),
            "trainer": rng.bit_generator.state}


def _set_rng_states(st: dict, rng: np.random.Generator) -> None:
    random.setstate(st["python"])
    np.random.set_state(st["numpy"])
    torch.set_rng_state(st["torch"])
    rng.bit_generator.state = st["trainer"]


def load_resume_state(path: Path, cfg: TrainConfig, fingerprint: str) -> dict:
    """The training state of OUT/last.pt, checked against this run's config and samples."""
    if not path.exists():
        raise FileNotFoundError(f"--resume: no checkpoint {path}")
    ck = torch.load(str(path), map_location="cpu", weights_only=False)
    st = ck.get("train_state")
    if st is None:
        raise ValueError(f"--resume: {path} holds no training state (written before resumable training)")
    new, defaults = asdict(cfg), asdict(TrainConfig())
    old = {**defaults, **ck["config"]}  # a field added since the checkpoint has its default
    diff = [f"{k}: checkpoint {old[k]!r}, given {v!r}" for k, v in new.items()
            if k not in RESUMABLE_CHANGES and old[k] != v]
    if old["lr_schedule"] != "constant" and old["epochs"] != cfg.epochs:  # the schedule spans the epochs
        diff.append(f"epochs: checkpoint {old['epochs']!r}, given {cfg.epochs!r} (the {old['lr_schedule']} "
                    "learning-rate schedule spans the epochs: cut such a run with --max-minutes)")
    if diff:
        raise ValueError(f"--resume: the run in {path.parent} was made with other settings ("
                         + "; ".join(diff) + f"); only {', '.join(RESUMABLE_CHANGES)} may change")
    if st["samples_sha256"] != fingerprint:
        raise ValueError(f"--resume: the run in {path.parent} was trained on other samples (scene ids differ)")
    return {**st, "state_dict": ck["state_dict"]}


def resumed_command(out_dir: str | Path, command: str) -> str:
    """`command` preceded by the earlier sessions' commands of the run in OUT (its summary.json)."""
    prev = Path(out_dir) / "summary.json"
    prev_cmd = json.loads(prev.read_text()).get("command") if prev.exists() else None
    return f"{prev_cmd} && {command}" if prev_cmd else command


def train(samples: list[GraspSample], cfg: TrainConfig, out_dir: str | Path, progress: bool = True,
          resume: bool = False) -> dict:
    """Train `cfg.model` on `samples`; returns a summary (history, best epoch, wall time, stop reason).

    resume: continue the run of OUT/last.pt (same settings and samples; `RESUMABLE_CHANGES` may
    differ, e.g. a larger `epochs`); `max_minutes` caps this invocation's time.
    """
    from tqdm import tqdm

    if not samples:
        raise ValueError("no training samples")
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    torch.set_num_threads(cfg.threads)
    set_seed(cfg.seed)
    model = build_model(cfg.model, cfg.doconv)
    heads = model.output_names
    spec = input_spec(cfg.model)
    opt = torch.optim.Adam(model.parameters(), lr=cfg.lr)
    tr_idx, va_idx = split_indices(len(samples), cfg.val_fraction, cfg.seed)
    rng = np.random.default_rng(cfg.seed)
    fingerprint = samples_fingerprint(samples)
    history, best, best_epoch, bad, start, done_s, session, stop = [], math.inf, -1, 0, 0, 0.0, 0, None
    if resume:
        st = load_resume_state(out / "last.pt", cfg, fingerprint)
        model.load_state_dict(st["state_dict"])
        opt.load_state_dict(st["optimizer"])
        _set_rng_states(st["rng"], rng)
        history, best, best_epoch, bad = st["history"], st["best_val_loss"], st["best_epoch"], st["bad_epochs"]
        start, done_s, session = st["epoch"], st["wall_time_s"], st["session"] + 1
        stop = "early_stopping" if st["stop_reason"] == "early_stopping" or bad >= cfg.patience else None
        log.info("%s resumed after epoch %d (best %d, %d epochs without improvement)", cfg.model, start,
                 best_epoch, bad)
    t0 = time.time()
    for epoch in range(start, cfg.epochs if stop is None else start):
        for group in opt.param_groups:
            group["lr"] = epoch_lr(cfg, epoch)
        model.train()
        order = rng.permutation(tr_idx)
        run = {}
        nb = 0
        bar = tqdm(batches(samples, order, cfg, spec, heads, rng, cfg.train_crop),
                   total=math.ceil(len(order) / cfg.batch_size), desc=f"{cfg.model} epoch {epoch + 1}/{cfg.epochs}",
                   disable=not progress, leave=False)
        for x, y, hw in bar:
            with torch.autocast("cpu", dtype=torch.bfloat16, enabled=cfg.bf16):
                outputs = model(x)
            ls = map_losses(outputs, y, heads, hw)
            loss = sum(v * loss_weight(k, cfg) for k, v in ls.items())
            opt.zero_grad(set_to_none=True)
            loss.backward()
            opt.step()
            nb += 1
            for k, v in ls.items():
                run[k] = run.get(k, 0.0) + float(v.detach())
            bar.set_postfix(loss=f"{float(loss.detach()):.4f}", q=f"{float(ls['quality'].detach()):.4f}")
        train_l = {k: v / max(nb, 1) for k, v in run.items()}
        train_l["total"] = mse_total(train_l)
        val_l = evaluate_loss(model, samples, va_idx, cfg, spec) if len(va_idx) else train_l
        session_s = time.time() - t0
        elapsed = done_s + session_s
        entry = {"epoch": epoch + 1, "train": train_l, "val": val_l, "elapsed_s": round(elapsed, 1),
                 "session": session}
        history.append(entry)
        log.info("%s epoch %d train %.5f val %.5f (%.0f s)", cfg.model, epoch + 1, train_l["total"],
                 val_l["total"], elapsed)
        ck = {"model_name": cfg.model, "state_dict": model.state_dict(), "epoch": epoch + 1,
              "config": asdict(cfg), "val_loss": val_l["total"]}
        if val_l["total"] < best:
            best, best_epoch, bad = val_l["total"], epoch + 1, 0
            _save_atomic(ck, out / "best.pt")
        else:
            bad += 1
        if bad >= cfg.patience:
            stop = "early_stopping"
            log.info("early stopping after epoch %d (best %d)", epoch + 1, best_epoch)
        elif epoch + 1 >= cfg.epochs:
            stop = "epoch_limit"
        elif cfg.max_minutes is not None and session_s > 60 * cfg.max_minutes:
            stop = "time_cap"
            log.info("time limit of %.1f min reached after epoch %d", cfg.max_minutes, epoch + 1)
        if stop is not None:
            entry["stopped"] = stop
        ck["train_state"] = {"optimizer": opt.state_dict(), "epoch": epoch + 1, "best_val_loss": best,
                             "best_epoch": best_epoch, "bad_epochs": bad, "rng": _rng_states(rng),
                             "history": history, "wall_time_s": elapsed, "session": session,
                             "stop_reason": stop, "samples_sha256": fingerprint}
        _save_atomic(ck, out / "last.pt")
        _write_atomic(json.dumps(history, indent=1), out / "history.json")
        if stop is not None:
            break
    if stop is None:  # nothing left to run (a resumed run that had reached its epochs)
        stop = "epoch_limit"
    wall = (history[-1]["elapsed_s"] if history else 0.0)
    summary = {"model": cfg.model, "config": asdict(cfg), "epochs": len(history), "best_epoch": best_epoch,
               "best_val_loss": best, "stop_reason": stop, "wall_time_s": round(max(wall, done_s), 1),
               "session_wall_time_s": round(time.time() - t0, 1), "resumed_from_epoch": start if resume else None,
               "n_train": int(len(tr_idx)), "n_val": int(len(va_idx)), "history": history}
    _write_atomic(json.dumps(summary, indent=1), out / "summary.json")
    return summary
