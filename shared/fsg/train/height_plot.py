"""A picture of a height head's errors: the top grasp's h against its label h_gt, per object class.

`fsg eval --data D --height-plot PNG` draws it from the scenes of one evaluation
(fsg.train.evaluate.SceneResult): one panel per class, each scene a dot (mm), the line h = h_gt and
the least-squares fit h = slope * h_gt + intercept (fsg.train.evaluate.height_fit) with its MAE and
bias. A slope below 1 with a positive intercept is a head that shrinks heights towards a mean.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from .evaluate import SceneResult, height_fit


def height_pairs(results: list[SceneResult]) -> dict[str, np.ndarray]:
    """{"all": (N, 2), class: (n, 2)} arrays of (h_gt, h) in metres of the scenes with both finite;
    a scene counts in each of its classes."""
    out: dict[str, list] = {"all": []}
    for r in results:
        if not (math.isfinite(r.height_m) and math.isfinite(r.height_true_m)):
            continue
        out["all"].append((r.height_true_m, r.height_m))
        for c in r.categories:
            out.setdefault(c, []).append((r.height_true_m, r.height_m))
    return {k: np.array(v, np.float64).reshape(-1, 2) for k, v in out.items()}


def plot_height_fit(results: list[SceneResult], path: str | Path, title: str) -> Path:
    """Write the figure of the module docstring to `path` (PNG); an error when no scene has a height."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    pairs = height_pairs(results)
    if not len(pairs["all"]):
        raise ValueError("no scene has both a predicted and a labelled height: nothing to plot")
    names = ["all"] + sorted(k for k in pairs if k != "all")
    cols = min(3, len(names))
    rows = math.ceil(len(names) / cols)
    fig, axes = plt.subplots(rows, cols, figsize=(4 * cols, 3.8 * rows), squeeze=False)
    top = max(float(pairs["all"].max()) * 1000, 10.0) * 1.05
    for ax, name in zip(axes.flat, names):
        p = pairs[name] * 1000
        ax.scatter(p[:, 0], p[:, 1], s=9, alpha=0.6)
        ax.plot([0, top], [0, top], "k--", lw=1, label="h = h_gt")
        fit = height_fit(pairs[name])
        text = f"n {len(p)}, MAE {np.mean(np.abs(p[:, 1] - p[:, 0])):.1f} mm, bias {np.mean(p[:, 1] - p[:, 0]):+.1f}"
        if fit:
            xs = np.array([0, top])
            ax.plot(xs, fit["height_slope"] * xs + fit["height_intercept_mm"], "r-", lw=1.2,
                    label=f"fit {fit['height_slope']:.2f} h_gt {fit['height_intercept_mm']:+.1f}")
        ax.set_title(f"{name}\n{text}", fontsize=9)
        ax.set_xlim(0, top)
        ax.set_ylim(0, top)
        ax.set_xlabel("label h_gt (mm)")
        ax.set_ylabel("top grasp's h (mm)")
        ax.legend(fontsize=7, loc="upper left")
    for ax in list(axes.flat)[len(names):]:
        ax.axis("off")
    fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    out = Path(path)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=110)
    plt.close(fig)
    return out
