"""`fsg eval`: grasp accuracy and height error of an ONNX grasp model on a test split.

The model runs through onnxruntime on the service's own pipeline: the samples are pre-processed
by fsg.preprocess (filter, crop, inpaint; see fsg.train.datasets), normalised with
fsg.preprocess.normalise_input from the model card's "input" section, and the output maps go
through fsg.postprocess.decode_outputs + detect_grasps (the service's post-processing).

Metrics (per scene, on its crop):
- grasp_accuracy (top-1): the best grasp matches any ground-truth rectangle by the Cornell rule
  (fsg.geometry.grasp_match: IoU > 0.25 and angle difference <= 30 deg); grasp_accuracy_top5: any
  of the 5 best grasps matches.
- height_mae_mm: |h - h_gt| of the best grasp, h_gt the height label of the matched rectangle
  (else the nearest rectangle by centre distance). h is the model's height head h*; for models
  without one (GG-CNN2 baselines) it is the measured height h_m = table height from a RANSAC
  plane fit of the crop minus the filled depth reading, as the service does (postprocess
  rank_grasps uses h_m as h* then). height_median_ae_mm: the median, robust to the depth
  outliers (specular spikes up to metres behind the surface) that dominate the baselines' mean.
  height_fused_mae_mm: the same for fsg.height_fusion's estimate (h* and h_m combined where they
  agree; the baselines' h* is h_m, so theirs equals height_mae_mm).
- height_bias_mm: the mean signed error h - h_gt; height_slope, height_intercept_mm: the fit
  h = slope * h_gt + intercept (slope 1, intercept 0: unbiased; below 1: heights shrunk to a mean),
  where the labels spread over at least HEIGHT_FIT_MIN_SPREAD_M.
- per_class: the same per object category (a scene counts in every category of its objects).
- inference_ms: median onnxruntime time of one (1, C, 300, 300) forward pass, on the execution
  provider and precision given (fsg.ort_session; `provider`, `precision` in the result: what ran).
"""

from __future__ import annotations

import json
import math
import time
from collections import defaultdict
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from fsg.geometry import D435_640x480, GeometryError, grasp_match, measured_height
from fsg.height_fusion import fuse_height
from fsg.ort_session import card_bf16_parity, make_session
from fsg.postprocess import decode_outputs, detect_grasps, limit_openings
from fsg.preprocess import PreprocessError, ensure_plane, normalise_input
from fsg.view import card_resolution

from .datasets import CROP_X0, CROP_Y0, GraspSample


@dataclass
class SceneResult:
    scene_id: str
    top1: bool
    top5: bool
    height_err_m: float
    categories: tuple[str, ...]
    height_fused_err_m: float = float("nan")  # of fsg.height_fusion's estimate
    height_m: float = float("nan")  # h of the best grasp (the head's h*, else h_m)
    height_true_m: float = float("nan")  # its label h_gt


def load_card(model_path: str | Path, card_path: str | Path | None = None) -> dict:
    """The model card next to the ONNX file (models/<name>.json), or one inferred from the graph."""
    p = Path(card_path) if card_path else Path(model_path).with_suffix(".json")
    if p.exists():
        return json.loads(p.read_text())
    c = make_session(model_path, "cpu").session.get_inputs()[0].shape[1]
    channels = ["depth", "r", "g", "b"] if c == 4 else ["depth"]
    return {"input": {"size": 300, "channels": channels,
                      "normalisation": {"depth": "subtract_mean_clip", "depth_clip": 1.0,
                                        "rgb": "scale_1_255_subtract_mean"}},
            "output": {"width_scale_px": 150.0, "height_scale_m": 0.2}, "postprocess": {}}


def measured_height_in_crop(depth: np.ndarray, x: float, y: float, crop_x0: int = CROP_X0,
                            crop_y0: int = CROP_Y0, intrinsics=None, plane=None) -> float:
    """h_m (metres) at view pixel (x, y): RANSAC table plane of the view's depth (or `plane`, that
    plane already fitted with the same intrinsics), with the view's intrinsics (default: the D435
    crop at crop_x0, crop_y0)."""
    intr = intrinsics or D435_640x480.cropped(crop_x0, crop_y0, depth.shape[1], depth.shape[0])
    try:
        plane = ensure_plane(depth, intr, plane)
        return measured_height(depth, intr, plane, x, y)
    except (PreprocessError, GeometryError):
        return float("nan")


def evaluate_scene(outputs: dict[str, np.ndarray], sample: GraspSample, card: dict, top_k: int = 5) -> SceneResult:
    """Score one scene from raw network outputs (the hand-built test feeds outputs directly)."""
    maps = decode_outputs(outputs, card.get("output"))
    grasps = detect_grasps(maps, top_k=top_k, postprocess=card.get("postprocess"))
    grasps, plane = _limited(grasps, sample, card)
    truths = sample.rects
    top1 = bool(truths) and any(grasp_match(grasps[0].grasp, t) for t in truths)
    top5 = bool(truths) and any(grasp_match(g.grasp, t) for g in grasps[:top_k] for t in truths)
    best = grasps[0]
    err = fused_err = h = h_gt = float("nan")
    cats: tuple[str, ...] = ()
    if truths:
        matched = [i for i, t in enumerate(truths) if grasp_match(best.grasp, t)]
        if matched:
            j = matched[0]
        else:
            d = [math.hypot(best.grasp.x - t.center[0], best.grasp.y - t.center[1]) for t in truths]
            j = int(np.argmin(d))
        if sample.categories:
            cats = tuple(sorted({c for cs in sample.categories for c in cs}))
        if sample.heights_m is not None:
            h_gt = float(sample.heights_m[j])
            h_meas = measured_height_in_crop(sample.depth, best.grasp.x, best.grasp.y, intrinsics=sample.intrinsics,
                                             plane=plane)
            h = best.h_pred if math.isfinite(best.h_pred) else h_meas
            err = abs(h - h_gt) if math.isfinite(h) else float("nan")
            if math.isfinite(h):
                fused_err = abs(fuse_height(h, best.h_sigma, h_meas).height_m - h_gt)
    return SceneResult(sample.scene_id, top1, top5, err, cats, fused_err, h, h_gt)


def _limited(grasps: list, sample: GraspSample, card: dict) -> tuple[list, object]:
    """(`grasps` through the service's opening limit (fsg.postprocess.limit_openings), the view
    depth's RANSAC table plane with the sample's intrinsics or None where none was fitted): each top
    is h* or, without a height head, the measured height; the table distance is the plane's (a
    metric view looks along the table normal). The plane is returned for the scene's h_m, so a
    scene is fitted once (the fit is seeded: the same plane either way)."""
    res = card_resolution(card.get("input"))
    if res is None or sample.intrinsics is None:
        return grasps, None
    try:
        plane = ensure_plane(sample.depth, sample.intrinsics, None)
    except (PreprocessError, GeometryError):
        return grasps, None
    heights = [g.h_pred if math.isfinite(g.h_pred) else
               measured_height(sample.depth, sample.intrinsics, plane, g.grasp.x, g.grasp.y) for g in grasps]
    return limit_openings(grasps, card.get("postprocess"), res, plane.d, heights), plane


#: The least spread of label heights (m) a height fit is made over: over a narrower one (a class of
#: flat objects, 1-5 mm) the slope is noise.
HEIGHT_FIT_MIN_SPREAD_M = 0.01


def height_fit(pairs: np.ndarray) -> dict:
    """Least-squares h = slope * h_gt + intercept over (h_gt, h) pairs in metres: a slope below 1 with a
    positive intercept is a head that shrinks heights towards a mean. Empty where the labels spread
    less than HEIGHT_FIT_MIN_SPREAD_M."""
    if len(pairs) < 2 or np.ptp(pairs[:, 0]) < HEIGHT_FIT_MIN_SPREAD_M:
        return {}
    slope, intercept = np.polyfit(pairs[:, 0], pairs[:, 1], 1)
    return {"height_slope": float(slope), "height_intercept_mm": float(intercept * 1000)}


def summarise(results: list[SceneResult]) -> dict:
    def block(rs):
        errs = [r.height_err_m for r in rs if math.isfinite(r.height_err_m)]
        fused = [r.height_fused_err_m for r in rs if math.isfinite(r.height_fused_err_m)]
        pairs = np.array([(r.height_true_m, r.height_m) for r in rs
                          if math.isfinite(r.height_m) and math.isfinite(r.height_true_m)]).reshape(-1, 2)
        return {"scenes": len(rs),
                "grasp_accuracy": float(np.mean([r.top1 for r in rs])) if rs else float("nan"),
                "grasp_accuracy_top5": float(np.mean([r.top5 for r in rs])) if rs else float("nan"),
                "height_mae_mm": float(np.mean(errs) * 1000) if errs else None,
                "height_median_ae_mm": float(np.median(errs) * 1000) if errs else None,
                "height_fused_mae_mm": float(np.mean(fused) * 1000) if fused else None,
                "height_bias_mm": float(np.mean(pairs[:, 1] - pairs[:, 0]) * 1000) if len(pairs) else None,
                **height_fit(pairs)}

    out = block(results)
    per = defaultdict(list)
    for r in results:
        for c in r.categories:
            per[c].append(r)
    out["per_class"] = {c: block(rs) for c, rs in sorted(per.items())}
    return out


def card_training_split(card: dict) -> dict:
    """{"train_dir", "val_fraction", "seed"} of the run that trained the card's grasp maps (its
    `training.hyperparameters`; a composite's grasp network's, fsg.train.compose): what
    `fsg eval --part` needs to rebuild that run's train / validation split (split_indices).
    ValueError when the card records no such run (a hand-written or pre-training card)."""
    t = card.get("training") or {}
    grasp = (t.get("composition") or {}).get("grasp")
    if grasp:
        t = grasp.get("training") or {}
    hp = t.get("hyperparameters") or {}
    if "val_fraction" not in hp or "seed" not in hp:
        raise ValueError("the model card records no training run (training.hyperparameters.val_fraction and "
                         ".seed): --part needs the run's split")
    return {"train_dir": (t.get("data") or {}).get("train_dir"), "val_fraction": float(hp["val_fraction"]),
            "seed": int(hp["seed"])}


def summarise_by(results: list[SceneResult], labels: dict[str, str]) -> dict[str, dict]:
    """{label: `summarise` of the scenes with that label} (labels: scene id -> group, e.g.
    fsg.sim.dataset_reader.scene_draw_labels; a scene without a label counts under "?")."""
    groups = defaultdict(list)
    for r in results:
        groups[labels.get(r.scene_id, "?")].append(r)
    return {k: summarise(v) for k, v in sorted(groups.items())}


def evaluate_model(model_path: str | Path, samples: list[GraspSample], card: dict | None = None,
                   threads: int = 2, progress: bool = True, provider: str = "cpu", precision: str = "fp32",
                   scenes: list[SceneResult] | None = None) -> dict:
    """Metrics of the module docstring; `provider` / `precision` as fsg.ort_session.make_session;
    `scenes`, where given, receives each scored scene's SceneResult (e.g. for fsg.train.height_plot)."""
    from tqdm import tqdm

    card = card or load_card(model_path)
    sess, provider, precision = make_session(model_path, provider, precision, threads,
                                             bf16_parity=card_bf16_parity(card))
    names = [o.name for o in sess.get_outputs()]
    spec = card["input"]
    uses_rgb = any(c in ("r", "g", "b") for c in spec["channels"])
    results, times = [], []
    samples = [s for s in samples if s.rects]  # scenes without any ground-truth grasp are not scored
    for s in tqdm(samples, desc=f"eval {Path(model_path).name}", unit="scene", disable=not progress):
        x = normalise_input(s.rgb if uses_rgb else None, s.depth, spec)[None]
        t = time.perf_counter()
        raw = sess.run(None, {"input": x})
        times.append(time.perf_counter() - t)
        results.append(evaluate_scene(dict(zip(names, raw)), s, card))
    if scenes is not None:
        scenes.extend(results)
    out = summarise(results)
    out["inference_ms"] = float(np.median(times) * 1000) if times else None
    out["onnxruntime_threads"] = threads
    out["provider"], out["precision"] = provider, precision
    return out


def erase_glass_samples(samples: list[GraspSample]) -> list[GraspSample]:
    """`samples` with the glass erased from the depth where they hold glass (fsg.train.augment.erase_glass,
    the training's erase), others as they are: a probe of how much a network finds glass by its colour
    alone, `fsg eval --erase-glass`."""
    from dataclasses import replace

    from .augment import erase_glass

    return [replace(s, depth=erase_glass(s.depth, s.glass_mask))
            if s.glass_mask is not None and s.glass_mask.any() else s for s in samples]


def format_table(name: str, m: dict) -> str:
    def fmt(v, pct=False):
        if v is None or (isinstance(v, float) and not math.isfinite(v)):
            return "   -  "
        return f"{100 * v:5.1f}%" if pct else f"{v:6.1f}"

    lines = [f"model {name}: {m['scenes']} scenes, inference {m.get('inference_ms') or float('nan'):.1f} ms",
             f"{'class':<12} {'scenes':>6} {'top-1':>7} {'top-5':>7} {'h MAE mm':>9}"]
    rows = [("all", m)] + list(m.get("per_class", {}).items())
    for cname, b in rows:
        lines.append(f"{cname:<12} {b['scenes']:>6} {fmt(b['grasp_accuracy'], True):>7} "
                     f"{fmt(b['grasp_accuracy_top5'], True):>7} {fmt(b['height_mae_mm']):>9}")
    return "\n".join(lines)
