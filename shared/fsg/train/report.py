"""Markdown results table from the model cards: `python -m fsg.train.report models`."""

from __future__ import annotations

import json
import sys
from pathlib import Path

ORDER = ("fsg", "ggcnn2-rgbd", "ggcnn2-depth")
CLASSES = ("transparent", "specular", "flat", "small", "opaque")


def _pct(v):
    return "-" if v is None else f"{100 * v:.1f}%"


def _mm(v):
    return "-" if v is None else f"{v:.1f}"


def results_table(models_dir: str | Path) -> str:
    cards = {}
    for name in ORDER:
        p = Path(models_dir) / f"{name}.json"
        if p.exists():
            cards[name] = json.loads(p.read_text())
    lines = ["| model | top-1 | top-5 | height MAE mm | " + " | ".join(f"{c} top-1" for c in CLASSES)
             + " | inference ms | train wall s | epochs |",
             "|---" * (7 + len(CLASSES)) + "|"]
    for name, c in cards.items():
        m = c.get("metrics", {})
        pc = m.get("per_class", {})
        lines.append(f"| {name} | {_pct(m.get('grasp_accuracy'))} | {_pct(m.get('grasp_accuracy_top5'))} | "
                     f"{_mm(m.get('height_mae_mm'))} | "
                     + " | ".join(_pct(pc.get(k, {}).get("grasp_accuracy")) for k in CLASSES)
                     + f" | {m.get('inference_ms', 0):.1f} | {c.get('training', {}).get('wall_time_s', '-')} | "
                     f"{c.get('training', {}).get('epochs', '-')} |")
    lines.append("")
    lines.append("Height MAE per class (mm, top grasp): " + "; ".join(
        f"{name}: " + ", ".join(f"{k} {_mm(v.get('height_mae_mm'))}" for k, v in
                                c.get("metrics", {}).get("per_class", {}).items())
        for name, c in cards.items()))
    return "\n".join(lines)


if __name__ == "__main__":
    print(results_table(sys.argv[1] if len(sys.argv) > 1 else "models"))
