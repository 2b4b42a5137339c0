"""`fsg bench height`: Table II, the height prediction at the top grasp vs ground truth.

For each unseen test object, `trials` seeded drops; the frame goes through POST /grasp (model
fsg); the true height at the top grasp pixel comes from the ideal depth over the table plane
(h = d_t - I_ideal for the downward camera). Reported per object: mean absolute error and the
standard deviation sigma of the prediction over the trials, millimetres.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from fsg.bench.report import markdown_table, write_json

from .trials import make_trials


def true_height_at(frame, x: float, y: float, r: int = 2) -> float:
    """True object height (m above the table) at a pixel, max over a small window."""
    plane_depth = frame.table_plane.depth_at(frame.camera, np.array([x]), np.array([y]))[0]
    xi, yi = int(round(x)), int(round(y))
    win = frame.depth_ideal[max(0, yi - r):yi + r + 1, max(0, xi - r):xi + r + 1]
    return float(max(0.0, plane_depth - float(np.median(win))))


def run(trials_per_object: int = 5, seed: int = 0, objects: list[str] | None = None,
        out_dir: str = "bench-results", json_path: str | None = None, models_dir: str = "models",
        model: str = "fsg", cell=None) -> dict:
    from fsg.sim.objects import object_library
    from tqdm import tqdm

    from ..sim_cell import SimCell

    specs = object_library("test")
    trials = make_trials(specs, trials_per_object, seed, objects)
    own = cell is None
    cell = cell or SimCell(sensor="fuzzy", seed=seed, models_dir=models_dir, executor=False)
    per_obj: dict[str, dict] = {}
    try:
        for t in tqdm(trials, desc="bench height", unit="trial"):
            spec = specs[t.object_index]
            with cell.scene():
                cell.world.remove_all()
                (body,) = cell.world.spawn([spec], t.rng())
                frame = cell.world.capture(np.random.default_rng([*t.seed, 7]))
            ans = cell.grasp_client.grasp(frame.rgb, frame.depth, frame.camera, frame.table_plane,
                                          model=model, top_k=1)
            g = ans["grasps"][0]
            truth = true_height_at(frame, g["pixel"]["x"], g["pixel"]["y"])
            d = per_obj.setdefault(spec.shape_id, {"family": spec.family, "categories": sorted(spec.categories),
                                                    "pred": [], "truth": [], "on_object": []})
            d["pred"].append(g["height"]["predicted_m"])
            d["truth"].append(truth)
            d["on_object"].append(bool(frame.seg[int(g["pixel"]["y"]), int(g["pixel"]["x"])] == body))
    finally:
        if own:
            cell.close()
    rows, out_rows = [], {}
    for sid, d in per_obj.items():
        p, tr = np.array(d["pred"], float), np.array(d["truth"], float)
        mae, sigma = float(np.mean(np.abs(p - tr)) * 1000), float(np.std(p) * 1000)
        out_rows[sid] = {**{k: d[k] for k in ("family", "categories")}, "abs_error_mm": mae, "sigma_mm": sigma,
                         "true_height_mm": float(np.mean(tr) * 1000), "trials": len(p)}
        rows.append([sid, d["family"], f"{np.mean(tr) * 1000:.1f}", f"{mae:.1f}", f"{sigma:.1f}"])
    mean_mae = float(np.mean([r["abs_error_mm"] for r in out_rows.values()])) if out_rows else float("nan")
    md = "## Table II (simulation): height prediction at the top grasp (mm)\n\n" + markdown_table(
        ["Object", "Family", "True height", "Absolute error", "sigma"], rows) + \
        f"\n\nMean absolute error over {len(out_rows)} objects: {mean_mae:.1f} mm\n"
    print(md, flush=True)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    (out / "height_bench.md").write_text(md)
    data = {"seed": seed, "trials_per_object": trials_per_object, "model": model,
            "mean_abs_error_mm": mean_mae, "objects": out_rows}
    write_json(json_path or out / "height_bench.json", data)
    return data
