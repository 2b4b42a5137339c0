"""Seeded trial scenes shared by every method of a benchmark run (same seed, same scenes).

Trial t of object o with seed s drops object o with a generator seeded from (s, o, t), so a
method never changes which scenes the others see.
"""

from __future__ import annotations

import re
from dataclasses import dataclass

import numpy as np

CATEGORY_ORDER = ("transparent", "specular", "flat", "small", "opaque")


@dataclass(frozen=True)
class Trial:
    index: int
    object_index: int
    repeat: int
    shape_id: str
    seed: tuple[int, int, int]

    def rng(self) -> np.random.Generator:
        return np.random.default_rng(list(self.seed))


def make_trials(specs, trials_per_object: int, seed: int, objects: list[str] | None = None) -> list[Trial]:
    """Trials for the objects (all, or those whose shape_id / family is in `objects`)."""
    chosen = [(i, s) for i, s in enumerate(specs)
              if not objects or s.shape_id in objects or s.family in objects]
    if not chosen:
        raise ValueError(f"no test object matches {objects}")
    out = []
    for i, s in chosen:
        for k in range(trials_per_object):
            out.append(Trial(len(out), i, k, s.shape_id, (int(seed), int(i), int(k))))
    return out


def reason_kind(reason: str) -> str:
    """A failure reason without its numbers, so that failures of one kind count together."""
    return re.sub(r"-?\d+\.\d+", "#", reason or "unknown")  # measured values, not "10 cm"


def summarise(records: list[dict]) -> dict:
    """Totals and success by category (an object counts in each of its categories)."""
    n = len(records)
    ok = sum(1 for r in records if r["success"])
    by_cat = {}
    for c in CATEGORY_ORDER:
        rs = [r for r in records if c in r["categories"]]
        if rs:
            k = sum(1 for r in rs if r["success"])
            by_cat[c] = {"attempts": len(rs), "successes": k, "success_rate": k / len(rs)}
    reasons: dict[str, int] = {}
    for r in records:
        if not r["success"]:
            key = reason_kind(r["reason"])
            reasons[key] = reasons.get(key, 0) + 1
    times = [r["inference_ms"] for r in records if r.get("inference_ms") is not None]
    return {"trials": n, "successes": ok, "failures": n - ok, "success_rate": ok / n if n else 0.0,
            "by_category": by_cat, "failure_reasons": dict(sorted(reasons.items(), key=lambda kv: -kv[1])),
            "inference_ms_mean": float(np.mean(times)) if times else None}
