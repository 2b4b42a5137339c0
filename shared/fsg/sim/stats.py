"""Sensor-model fidelity of a dataset, per material class (`fsg data stats`).

For each class in objects.CATEGORIES (transparent, specular, flat, small, opaque), over the
pixels of the objects of that class (an object with several attributes counts in each):

    missing_fraction          depth == 0
    error_over_10mm_fraction  valid and |depth - depth_ideal| > 10 mm
    missing_or_off_10mm       the sum of the two (the paper's "lose or corrupt" depth)
    within_5mm_fraction       valid and |error| <= 5 mm
    median_abs_error_mm       median |error| of the valid object pixels
    height_over_sigma         flat objects: mean over objects of |median reported height| /
                              sigma(z) (how far the object stands out of the table noise)
    highest_point_hit_rate    depth-only heuristic: the highest valid point of the depth image in
                              the centred 300 x 300 network crop (5 x 5 median filter first) lies
                              on (within 2 px of) an object of that class, over the scenes
                              showing one
    objects, scenes           counts

"depth" is the dataset's sensor depth (fuzzy unless generated with --sensor ideal).
"""

from __future__ import annotations

import cv2
import numpy as np

from .objects import CATEGORIES

CROP = (170, 90, 300, 300)  # x0, y0, w, h of the network input crop


def highest_point(depth: np.ndarray, crop=CROP, ksize: int = 5) -> tuple[int, int] | None:
    """(x, y) of the highest valid point (smallest depth) in the crop after a median filter."""
    x0, y0, w, h = crop
    d = depth[y0:y0 + h, x0:x0 + w].astype(np.float32)
    big = 100.0
    d = np.where(d > 0, d, big).astype(np.float32)
    d = cv2.medianBlur(d, ksize)
    if not np.any(d < big):
        return None
    i = int(np.argmin(d))
    return x0 + i % w, y0 + i // w


def scene_stats_accumulate(scene: dict, acc: dict, sigma_1m: float = 0.0015) -> None:
    depth, ideal, seg = scene["depth"], scene["depth_ideal"], scene["seg"]
    plane = scene["table_plane"]
    n, d_off = np.asarray(plane[:3]), float(plane[3])
    fx, fy, cx, cy = scene["intrinsics"]
    hp = highest_point(depth)
    near = None
    if hp is not None:
        x, y = hp
        near = seg[max(0, y - 2):y + 3, max(0, x - 2):x + 3]
    cats_in_scene = set()
    for o in scene["objects"]:
        m = seg == o["index"]
        if not m.any():
            continue
        dv, iv = depth[m], ideal[m]
        valid = dv > 0
        err = np.abs(dv - iv)
        for c in o["categories"]:
            a = acc[c]
            a["pixels"] += int(m.sum())
            a["missing"] += int((~valid).sum())
            a["off10"] += int((valid & (err > 0.010)).sum())
            a["within5"] += int((valid & (err <= 0.005)).sum())
            a["errors"].append(err[valid].astype(np.float32))
            a["objects"] += 1
            cats_in_scene.add(c)
            if c == "flat" and valid.any():
                ys, xs = np.nonzero(m)
                z = dv[valid]
                u, v = xs[valid], ys[valid]
                P = np.stack([(u - cx) * z / fx, (v - cy) * z / fy, z], -1)
                h = P @ n + d_off
                a["height_sigma"].append(float(abs(np.median(h)) / (sigma_1m * float(np.median(z)) ** 2)))
    for c in cats_in_scene:
        acc[c]["scenes"] += 1
        hit = False
        if near is not None:
            idx = {o["index"] for o in scene["objects"] if c in o["categories"]}
            hit = bool(np.isin(near, list(idx)).any())
        acc[c]["hits"] += int(hit)


def dataset_stats(path, max_scenes: int | None = None) -> dict:
    """Statistics (dict keyed by class, plus "_meta") of a dataset directory."""
    from tqdm import tqdm

    from .dataset_reader import load_dataset

    ds = load_dataset(path)
    sigma = float(ds.manifest.get("sensor_config", {}).get("sigma_1m", 0.0015) or 0.0015)  # fuzzy default
    acc = {c: {"pixels": 0, "missing": 0, "off10": 0, "within5": 0, "errors": [], "objects": 0, "scenes": 0,
               "hits": 0, "height_sigma": []} for c in CATEGORIES}
    n = len(ds) if max_scenes is None else min(len(ds), max_scenes)
    for i in tqdm(range(n), unit="scene", desc="stats", leave=False):
        scene_stats_accumulate(ds[i], acc, sigma)
    out = {}
    for c, a in acc.items():
        px = max(a["pixels"], 1)
        errs = np.concatenate(a["errors"]) if a["errors"] else np.zeros(0)
        out[c] = {
            "objects": a["objects"], "scenes": a["scenes"], "pixels": a["pixels"],
            "missing_fraction": a["missing"] / px,
            "error_over_10mm_fraction": a["off10"] / px,
            "missing_or_off_10mm": (a["missing"] + a["off10"]) / px,
            "within_5mm_fraction": a["within5"] / px,
            "median_abs_error_mm": float(np.median(errs) * 1000) if len(errs) else float("nan"),
            "highest_point_hit_rate": a["hits"] / a["scenes"] if a["scenes"] else float("nan"),
        }
        if c == "flat":
            out[c]["height_over_sigma"] = float(np.mean(a["height_sigma"])) if a["height_sigma"] else float("nan")
    out["_meta"] = {"scenes": n, "sensor": ds.manifest.get("sensor"), "split": ds.manifest.get("split"),
                    "generator_version": ds.manifest.get("generator_version"), "sigma_1m": sigma}
    return out


def format_stats(st: dict) -> str:
    cols = (("missing", "missing_fraction"), ("off>10mm", "error_over_10mm_fraction"),
            ("miss|off", "missing_or_off_10mm"), ("within5mm", "within_5mm_fraction"),
            ("med_err_mm", "median_abs_error_mm"), ("hp_hit", "highest_point_hit_rate"))
    head = f"{'class':12s} {'objects':>7s} " + " ".join(f"{c:>10s}" for c, _ in cols)
    lines = [f"{st['_meta']['scenes']} scenes, sensor={st['_meta']['sensor']}, split={st['_meta']['split']}", head]
    for c in CATEGORIES:
        r = st[c]
        lines.append(f"{c:12s} {r['objects']:7d} " + " ".join(f"{r[k]:10.3f}" for _, k in cols))
    lines.append("missing = missing_fraction, off>10mm = error_over_10mm_fraction, miss|off = their sum, "
                 "within5mm = within_5mm_fraction, med_err_mm = median_abs_error_mm (valid pixels), "
                 "hp_hit = highest_point_hit_rate (depth-only highest point lies on the object)")
    if "height_over_sigma" in st.get("flat", {}):
        lines.append(f"flat objects stand {st['flat']['height_over_sigma']:.2f} noise sigmas above the table "
                     "(|median reported height| / sigma(z))")
    return "\n".join(lines)
