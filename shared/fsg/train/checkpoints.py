"""The files of a training run in OUT (best.pt, last.pt, history.json, summary.json): written
atomically, and what a resume needs: the training state of last.pt checked against the run's
settings and samples, every generator's state, and the command that made the run."""

from __future__ import annotations

import hashlib
import json
import os
import random
from dataclasses import asdict
from pathlib import Path

import numpy as np
import torch

from .config import RESUMABLE_CHANGES, TrainConfig
from .datasets import GraspSample


def samples_fingerprint(samples: list[GraspSample]) -> str:
    """sha256 over the scene ids and grasp counts: a resumed run must see the same samples."""
    h = hashlib.sha256()
    for smp in samples:
        h.update(f"{smp.scene_id}/{len(smp.rects)};".encode())
    return h.hexdigest()


def save_atomic(obj, path: Path) -> None:
    """torch.save via a temporary file: a run killed while saving keeps the previous checkpoint."""
    tmp = path.with_name(path.name + ".tmp")
    torch.save(obj, tmp)
    os.replace(tmp, path)


def write_atomic(text: str, path: Path) -> None:
    """`text` written via a temporary file (a run killed while writing keeps the previous file)."""
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(text)
    os.replace(tmp, path)


def rng_states(rng: np.random.Generator) -> dict:
    """The python, numpy, torch and trainer generators' states (a resume restores them)."""
    return {"python": random.getstate(), "numpy": np.random.get_state(), "torch": torch.get_rng_state(),
            "trainer": rng.bit_generator.state}


def set_rng_states(st: dict, rng: np.random.Generator) -> None:
    """Restore the generators' states of `rng_states`."""
    random.setstate(st["python"])
    np.random.set_state(st["numpy"])
    torch.set_rng_state(st["torch"])
    rng.bit_generator.state = st["trainer"]


def recorded_config(path: Path) -> dict:
    """The TrainConfig fields recorded in the checkpoint at `path` ({} where there is none)."""
    if not Path(path).exists():
        return {}
    ck = torch.load(str(path), map_location="cpu", weights_only=False)
    return dict(ck.get("config") or {})


def recorded_bf16(path: Path) -> bool | None:
    """The bf16 autocast choice recorded in the checkpoint at `path` (None where there is none)."""
    return recorded_config(path).get("bf16")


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


COMMANDS_FILE = "commands.txt"


def resumed_command(out_dir: str | Path, command: str) -> str:
    """`command` preceded by the earlier sessions' commands of the run in OUT: OUT/commands.txt (one
    line per invocation, written when it starts, so a session that was killed is listed too), else
    the summary.json of a run older than that file."""
    log_path = Path(out_dir) / COMMANDS_FILE
    if log_path.exists():
        prev = [ln for ln in log_path.read_text().splitlines() if ln.strip()]
        return " && ".join([*prev, command])
    prev = Path(out_dir) / "summary.json"
    prev_cmd = json.loads(prev.read_text()).get("command") if prev.exists() else None
    return f"{prev_cmd} && {command}" if prev_cmd else command


def record_command(out_dir: str | Path, command: str, resume: bool) -> str:
    """Log this invocation's `command` in OUT/commands.txt (a fresh run starts the file anew) and
    return the run's whole command: every invocation so far, joined with ' && '."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    whole = resumed_command(out, command) if resume else command
    log_path = out / COMMANDS_FILE
    if resume and log_path.exists():
        with log_path.open("a") as f:
            f.write(command + "\n")
    else:  # a fresh run, or a resumed one from before the log: its earlier command(s) first
        log_path.write_text(whole.replace(" && ", "\n") + "\n")
    return whole
