"""The settings of a training run (`TrainConfig`, what `fsg train` sets) and its learning-rate
schedule per epoch."""

from __future__ import annotations

import math
from dataclasses import dataclass

from fsg.model import HEIGHT_SCALE_M, WIDTH_SCALE_PX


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


#: TrainConfig.rgb_norm -> the card's normalisation.rgb (fsg.preprocess.RGB_NORMALISATIONS)
RGB_NORMS = {"mean": "scale_1_255_subtract_mean", "standardise": "standardise"}
GLASS_ERASE_HEIGHTS = ("learn", "skip")  # an erased sample's height loss: learnt, or weight 0


@dataclass
class TrainConfig:
    """A training run's settings: model name, epochs, batch size (samples), learning rate and its
    schedule, seeds, the validation share (0..1), early-stopping patience (epochs), the training
    window (px of the 300 x 300 input), CPU threads, bf16 autocast, augmentation, a time cap
    (minutes, per invocation), the label scales (px, m), the height losses' weights and the share of
samples whose glass is erased from the depth (fsg.train.augment.erase_glass) and the share whose
colour image is dropped (fsg.train.augment.drop_rgb), the colour input's normalisation, and for a
fine-tune the checkpoint it starts from and the heads it trains (fsg.train.finetune)."""

    model: str = "fsg"
    epochs: int = 30
    batch_size: int = 32
    lr: float = 3e-3
    doconv: bool | None = None  # None: the model's own choice (FSG: DO-Conv); False: plain convolutions
    filters: tuple[int, int, int, int] | None = None  # None: the model's own (fsg.model.networks.SPECS); else f0..f3
    lr_schedule: str = "constant"  # "cosine": lr -> lr * lr_min_fraction over `epochs` (per epoch)
    lr_min_fraction: float = 0.05
    seed: int = 0
    val_fraction: float = 0.1
    patience: int = 6
    train_crop: int = 160
    threads: int = 2
    bf16: bool | None = None  # bf16 autocast; None = auto (`resolve_bf16`), recorded resolved
    augment: bool = True
    photometric: bool = True  # colour / light / noise / depth-disturbance step of the augmentation
    max_minutes: float | None = None
    width_scale_px: float = WIDTH_SCALE_PX
    height_scale_m: float = HEIGHT_SCALE_M
    height_loss_weight: float = 1.0  # 1 = plain sum of per-map MSE (paper); >1 trains the H head harder
    height_nll_weight: float = 1.0  # weight of the height_logvar head's Gaussian NLL (fsg)
    height_loss_region: str = "map"  # "grasps": the height terms over the labelled grasp pixels only
    glass_erase_p: float = 0.0  # per augmented sample with glass: probability its glass is erased from the depth
    glass_erase_see_through: float = 0.0  # per erased sample: probability the glass is seen through (sensor texture kept)
    glass_erase_height: str = "learn"  # an erased sample's height loss (GLASS_ERASE_HEIGHTS): "learn", or "skip" (weight 0)
    rgb_drop_p: float = 0.0  # per augmented sample with colour: probability its colour image is made one flat colour
    rgb_norm: str = "mean"  # the colour input's normalisation (RGB_NORMS): GG-CNN's global mean, or "standardise"
    init_from: str | None = None  # a checkpoint (best.pt / last.pt) whose weights start the run (fsg.train.finetune)
    train_heads: str | None = None  # "height,height_logvar": train only these heads, the rest frozen; None: all


def resolve_bf16(choice: bool | None, recorded: bool | None = None, flags: frozenset[str] | None = None) -> bool:
    """bf16 autocast or not: `choice` where given; else a resumed run's `recorded` choice; else bf16 only
    where the CPU computes it natively (AMX or AVX-512 bf16, `fsg.ort_session.cpu_has_bf16`). Elsewhere
    PyTorch emulates bf16: a training step of FSG (batch 32, 160 px, 1 thread) took 65 s against 4.8 s
    in fp32 on an AVX2-only AMD EPYC, while on AMX bf16 is about 2.5x faster than fp32."""
    if choice is not None:
        return bool(choice)
    if recorded is not None:
        return bool(recorded)
    from fsg.ort_session import cpu_has_bf16

    return cpu_has_bf16(flags)


#: TrainConfig fields a resumed run may change (they do not alter the epochs already run).
RESUMABLE_CHANGES = ("epochs", "max_minutes", "threads", "patience")
#: Why a run stopped (summary "stop_reason", history "stopped").
STOP_REASONS = ("epoch_limit", "early_stopping", "time_cap")
