"""Fine-tuning a trained network: start from a checkpoint's weights (`TrainConfig.init_from`) and,
optionally, train only some output heads with the rest frozen (`TrainConfig.train_heads`).

The use it was made for: a trunk whose grasp maps were trained with an augmentation that suits
them (glass erased from the depth) while its height head learnt a bias from the same augmentation.
Retraining the `height` and `height_logvar` 1x1 heads on honest depth changes no grasp output. An
integrator can recalibrate the height head on a cell's own data the same way.
"""

from __future__ import annotations

from pathlib import Path

import torch
from torch import nn

from fsg.digest import sha256_file

#: TrainConfig fields a fine-tune must share with its source checkpoint: what the input means and
#: how the labels are scaled (a mismatch would feed the trunk inputs it never saw).
SHARED_WITH_SOURCE = ("rgb_norm", "width_scale_px", "height_scale_m")


def parse_heads(text: str | None, heads: tuple[str, ...]) -> tuple[str, ...] | None:
    """ "height,height_logvar" -> ("height", "height_logvar"), checked against the model's `heads`;
    None or "" -> None (train every parameter)."""
    if not text:
        return None
    names = tuple(h.strip() for h in text.split(",") if h.strip())
    unknown = [h for h in names if h not in heads]
    if unknown or not names:
        raise ValueError(f"train_heads: {', '.join(unknown) or repr(text)} not among the model's heads "
                         f"{', '.join(heads)}")
    return names


def load_init_weights(model: nn.Module, cfg) -> dict:
    """Load `cfg.init_from` (a best.pt / last.pt of `fsg train`) into `model`; returns its provenance
    {"path", "sha256", "epoch", "model"} for the summary and the card. ValueError naming the field
    when the file is missing, holds another model or was trained with another input or label scale."""
    path = Path(cfg.init_from)
    if not path.is_file():
        raise ValueError(f"init_from: no checkpoint file {path}")
    try:
        ck = torch.load(str(path), map_location="cpu", weights_only=False)
    except Exception as exc:  # a truncated or foreign file
        raise ValueError(f"init_from: {path} is not a training checkpoint ({exc})") from exc
    if not isinstance(ck, dict) or "state_dict" not in ck:
        raise ValueError(f"init_from: {path} is not a training checkpoint (no state_dict)")
    if ck.get("model_name") != cfg.model:
        raise ValueError(f"init_from: {path} holds a {ck.get('model_name')!r} model, not {cfg.model!r}")
    from .config import TrainConfig

    src = {**vars(TrainConfig()), **ck.get("config", {})}
    diff = [f"{k}: checkpoint {src[k]!r}, given {getattr(cfg, k)!r}" for k in SHARED_WITH_SOURCE
            if src[k] != getattr(cfg, k)]
    if diff:
        raise ValueError(f"init_from: {path} was trained with other settings ({'; '.join(diff)})")
    try:
        model.load_state_dict(ck["state_dict"])
    except RuntimeError as exc:  # other layers, e.g. DO-Conv against plain convolutions (--no-doconv)
        raise ValueError(f"init_from: {path} does not fit this network (doconv={model.spec.doconv}): "
                         f"{str(exc).splitlines()[0]}") from exc
    return {"path": str(path), "sha256": sha256_file(path), "epoch": ck.get("epoch"), "model": ck.get("model_name")}


def trainable_parameters(model: nn.Module, heads: tuple[str, ...] | None) -> list[nn.Parameter]:
    """The parameters the optimiser updates: all of them (heads None), or only those of the named
    heads, every other parameter frozen (requires_grad False, so no gradient reaches the trunk
    and its backward pass is not computed)."""
    if heads is None:
        return list(model.parameters())
    keep = {id(p) for h in heads for p in model.heads[h].parameters()}
    for p in model.parameters():
        p.requires_grad_(id(p) in keep)
    return [p for p in model.parameters() if id(p) in keep]
