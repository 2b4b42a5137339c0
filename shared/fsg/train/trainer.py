"""Training loop: MSE per output map, Adam, batch 32, 90/10 split, bf16 autocast on the CPU.

Samples (fsg.train.datasets.GraspSample, pre-processed crops held in memory) are augmented
online (fsg.train.augment), labels painted from the transformed rectangles (fsg.train.labels)
and normalised with the service's fsg.preprocess.normalise_input using the model card's input
spec. To save CPU time, training steps see a random `train_crop` x `train_crop` window (default
160 px, around a random grasp) of the normalised 300 x 300 input; the network is fully
convolutional, normalisation is computed over the whole 300 x 300 crop exactly as at inference,
and validation runs on the full 300 x 300 input. Deterministic for a seed (single process).
Checkpoints: OUT/best.pt (lowest validation loss), OUT/last.pt; OUT/history.json per epoch.
"""

from __future__ import annotations

import json
import logging
import math
import time
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np
import torch

from fsg.model import HEIGHT_SCALE_M, SPECS, WIDTH_SCALE_PX, build_model
from fsg.preprocess import normalise_input

from .augment import augment
from .datasets import GraspSample
from .labels import paint_labels, stack_labels

log = logging.getLogger(__name__)


def input_spec(model_name: str) -> dict:
    """The model card "input" section for a model: channels and GG-CNN normalisation."""
    spec = SPECS[model_name]
    return {"size": 300, "channels": list(spec.channels),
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
    seed: int = 0
    val_fraction: float = 0.1
    patience: int = 6
    train_crop: int = 160
    threads: int = 2
    bf16: bool = True
    augment: bool = True
    max_minutes: float | None = None
    width_scale_px: float = WIDTH_SCALE_PX
    height_scale_m: float = HEIGHT_SCALE_M
    height_loss_weight: float = 1.0  # 1 = plain sum of per-map MSE (paper); >1 trains the H head harder


def make_example(s: GraspSample, spec: dict, heads: tuple[str, ...], rng: np.random.Generator | None,
                 cfg: TrainConfig, crop: int | None = None) -> tuple[np.ndarray, np.ndarray, float]:
    """(input (C, S, S), labels (len(heads), S, S), height_weight) for one sample; rng=None: no augmentation."""
    rgb, depth, rects = s.rgb, s.depth, s.rects
    extra = [s.height_map_m] if s.height_map_m is not None else []
    if rng is not None and cfg.augment:
        rgb, depth, rects, extra = augment(rng, rgb, depth, rects, extra)
    maps = paint_labels(rects, depth.shape, heights_m=s.heights_m,
                        height_map_m=extra[0] if (extra and s.heights_m is None) else None,
                        width_scale_px=cfg.width_scale_px, height_scale_m=cfg.height_scale_m)
    x = normalise_input(rgb if "r" in spec["channels"] else None, depth, spec)
    y = stack_labels(maps, heads)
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
    """MSE per map (float32); the height loss only over samples that carry height labels."""
    losses = {}
    for i, (name, out) in enumerate(zip(heads, outputs, strict=True)):
        err = (out.float() - target[:, i:i + 1]) ** 2
        if name == "height":
            per = err.mean(dim=(1, 2, 3))
            losses[name] = (per * height_weight).sum() / height_weight.sum().clamp(min=1.0)
        else:
            losses[name] = err.mean()
    return losses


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
    tot, n = {h: 0.0 for h in heads}, 0
    with torch.no_grad(), torch.autocast("cpu", dtype=torch.bfloat16, enabled=cfg.bf16):
        for x, y, hw in batches(samples, idx, cfg, spec, heads, None, None):
            ls = map_losses(model(x), y, heads, hw)
            for k, v in ls.items():
                tot[k] += float(v) * len(x)
            n += len(x)
    out = {k: v / max(n, 1) for k, v in tot.items()}
    out["total"] = sum(out.values())
    return out


def set_seed(seed: int) -> None:
    torch.manual_seed(seed)
    np.random.seed(seed % (2 ** 32))
    torch.use_deterministic_algorithms(True, warn_only=True)


def train(samples: list[GraspSample], cfg: TrainConfig, out_dir: str | Path, progress: bool = True) -> dict:
    """Train `cfg.model` on `samples`; returns a summary (history, best epoch, wall time)."""
    from tqdm import tqdm

    if not samples:
        raise ValueError("no training samples")
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    torch.set_num_threads(cfg.threads)
    set_seed(cfg.seed)
    model = build_model(cfg.model)
    heads = model.output_names
    spec = input_spec(cfg.model)
    opt = torch.optim.Adam(model.parameters(), lr=cfg.lr)
    tr_idx, va_idx = split_indices(len(samples), cfg.val_fraction, cfg.seed)
    rng = np.random.default_rng(cfg.seed)
    history, best, best_epoch, bad = [], math.inf, -1, 0
    t0 = time.time()
    for epoch in range(cfg.epochs):
        model.train()
        order = rng.permutation(tr_idx)
        run = {h: 0.0 for h in heads}
        nb = 0
        bar = tqdm(batches(samples, order, cfg, spec, heads, rng, cfg.train_crop),
                   total=math.ceil(len(order) / cfg.batch_size), desc=f"{cfg.model} epoch {epoch + 1}/{cfg.epochs}",
                   disable=not progress, leave=False)
        for x, y, hw in bar:
            with torch.autocast("cpu", dtype=torch.bfloat16, enabled=cfg.bf16):
                outputs = model(x)
            ls = map_losses(outputs, y, heads, hw)
            loss = sum(v * (cfg.height_loss_weight if k == "height" else 1.0) for k, v in ls.items())
            opt.zero_grad(set_to_none=True)
            loss.backward()
            opt.step()
            nb += 1
            for k, v in ls.items():
                run[k] += float(v.detach())
            bar.set_postfix(loss=f"{float(loss.detach()):.4f}", q=f"{float(ls['quality'].detach()):.4f}")
        train_l = {k: v / max(nb, 1) for k, v in run.items()}
        train_l["total"] = sum(train_l.values())
        val_l = evaluate_loss(model, samples, va_idx, cfg, spec) if len(va_idx) else train_l
        elapsed = time.time() - t0
        history.append({"epoch": epoch + 1, "train": train_l, "val": val_l, "elapsed_s": round(elapsed, 1)})
        log.info("%s epoch %d train %.5f val %.5f (%.0f s)", cfg.model, epoch + 1, train_l["total"],
                 val_l["total"], elapsed)
        ck = {"model_name": cfg.model, "state_dict": model.state_dict(), "epoch": epoch + 1,
              "config": asdict(cfg), "val_loss": val_l["total"]}
        torch.save(ck, out / "last.pt")
        if val_l["total"] < best:
            best, best_epoch, bad = val_l["total"], epoch + 1, 0
            torch.save(ck, out / "best.pt")
        else:
            bad += 1
        (out / "history.json").write_text(json.dumps(history, indent=1))
        if bad >= cfg.patience:
            log.info("early stopping after epoch %d (best %d)", epoch + 1, best_epoch)
            break
        if cfg.max_minutes is not None and elapsed > 60 * cfg.max_minutes:
            log.info("time limit of %.1f min reached after epoch %d", cfg.max_minutes, epoch + 1)
            break
    summary = {"model": cfg.model, "config": asdict(cfg), "epochs": len(history), "best_epoch": best_epoch,
               "best_val_loss": best, "wall_time_s": round(time.time() - t0, 1),
               "n_train": int(len(tr_idx)), "n_val": int(len(va_idx)), "history": history}
    (out / "summary.json").write_text(json.dumps(summary, indent=1))
    return summary
