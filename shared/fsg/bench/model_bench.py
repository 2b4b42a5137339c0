"""`fsg bench model`: inference time per model and runtime, all in one run.

Variants: torch eager fp32, torch eager bf16 autocast, onnxruntime fp32 (the shipped file) and
onnxruntime int8 (static QDQ quantisation calibrated on real test inputs). The int8 variant is
accepted only if its top-1 grasp accuracy on the test split stays within 1 point of fp32; the
verdict is part of the result. Times are per single 300 x 300 image (batch 1), milliseconds,
median, p90 and p95 over `repeats` after `warmup` runs.

Execution providers (`RUNTIMES`, fsg.ort_session): CPU provider fp32, OpenVINO fp32 and OpenVINO
bf16, each timed and scored (top-1, height MAE) on the test split (and on out-of-distribution
splits, `ood_dirs`, e.g. the suites of fsg.train.ood in data/ood/<suite>) against the CPU provider
in fp32. Parity (`parity`): top-1 at most
`PARITY_TOP1_POINTS` lower and height MAE at most `PARITY_HEIGHT_MM` higher. `write_cards` records
the bf16 verdict in each model card's `runtime` key, which keeps provider `auto` off bf16 for a
model that failed it.
"""

from __future__ import annotations

import json
import math
import statistics
import time
from pathlib import Path

import numpy as np

from ..ort_session import make_session
from .report import print_table, write_json

VARIANTS = ("torch-fp32", "torch-bf16", "ort-fp32", "ort-int8")
RUNTIMES = (("cpu", "fp32"), ("openvino", "fp32"), ("openvino", "bf16"))
PARITY_TOP1_POINTS = 1.0
PARITY_HEIGHT_MM = 0.5


def _time(fn, repeats: int, warmup: int) -> dict:
    for _ in range(warmup):
        fn()
    ts = []
    for _ in range(repeats):
        t = time.perf_counter()
        fn()
        ts.append((time.perf_counter() - t) * 1000)
    ts.sort()
    return {"median_ms": round(statistics.median(ts), 3), "p90_ms": round(ts[int(0.9 * (len(ts) - 1))], 3),
            "p95_ms": round(ts[math.ceil(0.95 * len(ts)) - 1], 3), "min_ms": round(ts[0], 3)}


def _test_samples(data_dir: str | None, n: int, card: dict):
    """Pre-processed test samples (fsg.train.datasets, the service's pre-processing at the card's ground
    resolution), or []."""
    if not data_dir:
        return []
    from ..train.datasets import load_samples
    from ..view import card_resolution

    return load_samples(data_dir, limit=n, resolution_m=card_resolution(card.get("input")))


def _calibration_inputs(card: dict, samples, n: int, seed: int) -> list[np.ndarray]:
    """Network inputs of real test scenes normalised as the service does (noise without data)."""
    from ..preprocess import normalise_input

    spec = card["input"]
    uses_rgb = any(c in ("r", "g", "b") for c in spec["channels"])
    if samples:
        return [normalise_input(s.rgb if uses_rgb else None, s.depth, spec)[None] for s in samples[:n]]
    rng = np.random.default_rng(seed)
    c = len(spec["channels"])
    return [rng.normal(0, 0.3, (1, c, 300, 300)).astype(np.float32) for _ in range(n)]


def quantize_int8(fp32_path: Path, out_path: Path, calib: list[np.ndarray]) -> Path:
    """Static int8 QDQ quantisation of an ONNX grasp network (per-channel weights)."""
    from onnxruntime.quantization import CalibrationDataReader, QuantFormat, QuantType, quantize_static

    class Reader(CalibrationDataReader):
        def __init__(self):
            self._it = iter(calib)

        def get_next(self):
            x = next(self._it, None)
            return None if x is None else {"input": x}

    quantize_static(str(fp32_path), str(out_path), Reader(), quant_format=QuantFormat.QDQ,
                    activation_type=QuantType.QUInt8, weight_type=QuantType.QInt8, per_channel=True)
    return out_path


def parity(ref: dict, other: dict) -> dict:
    """`other`'s fsg-eval metrics against the reference `ref` (CPU provider fp32) by the parity rule."""
    d_top1 = 100 * (other["grasp_accuracy"] - ref["grasp_accuracy"])
    a, b = ref.get("height_mae_mm"), other.get("height_mae_mm")
    d_h = None if a is None or b is None else b - a
    ok = d_top1 >= -PARITY_TOP1_POINTS - 1e-9 and (d_h is None or d_h <= PARITY_HEIGHT_MM + 1e-9)
    return {"top1_delta_points": round(d_top1, 2), "height_mae_delta_mm": None if d_h is None else round(d_h, 3),
            "ok": bool(ok)}


def runtime_record(ref: dict[str, dict], bf16: dict[str, dict], onnx_sha256: str) -> dict:
    """A card's `runtime` key: the bf16 verdict from fsg-eval metrics per split, CPU fp32 vs OpenVINO bf16."""
    import onnxruntime as ort

    checks = {split: {"scenes": ref[split]["scenes"], "top1_fp32": ref[split]["grasp_accuracy"],
                      "top1_bf16": bf16[split]["grasp_accuracy"],
                      "height_mae_mm_fp32": ref[split]["height_mae_mm"],
                      "height_mae_mm_bf16": bf16[split]["height_mae_mm"], **parity(ref[split], bf16[split])}
              for split in ref}
    return {"bf16_parity": all(c["ok"] for c in checks.values()), "onnx_sha256": onnx_sha256,
            "provider": "openvino", "precision": "bf16", "onnxruntime": ort.__version__,
            "rule": f"top-1 at most {PARITY_TOP1_POINTS:g} point lower and height MAE at most "
                    f"{PARITY_HEIGHT_MM:g} mm higher than the CPU provider in fp32", "checks": checks}


def check_bf16(onnx_path: Path, card: dict, suites: dict[str, list], ref: dict[str, dict], threads: int) -> dict | None:
    """The `runtime` record of `onnx_path` (fsg release): OpenVINO bf16 scored on `suites` against the CPU
    fp32 metrics `ref`; None where no OpenVINO bf16 session starts (no provider, or a CPU without native
    bf16, where OpenVINO runs fp32) or there is nothing to score."""
    from ..train.evaluate import evaluate_model

    if not any(suites.values()):
        return None
    bf16 = {k: evaluate_model(onnx_path, v, card, threads, False, "openvino", "bf16") for k, v in suites.items() if v}
    if any((m["provider"], m["precision"]) != ("openvino", "bf16") for m in bf16.values()):
        return None
    return runtime_record({k: ref[k] for k in bf16}, bf16, card.get("onnx_sha256", ""))


def select_runtimes(provider: str | None = None, precision: str | None = None) -> list[tuple[str, str]]:
    """RUNTIMES matching `provider` / `precision` (None or auto: any), always led by the CPU fp32 reference."""
    return [rt for rt in RUNTIMES if rt == RUNTIMES[0] or (provider in (None, "auto", rt[0])
                                                           and precision in (None, "auto", rt[1]))]


def bench_runtimes(onnx_path: Path, card: dict, x: np.ndarray, suites: dict[str, list], threads: int,
                   repeats: int, warmup: int, runtimes=RUNTIMES) -> list[dict]:
    """One entry per runtime (CPU fp32 first): what ran, latency, per split fsg-eval metrics and parity."""
    from ..train.evaluate import evaluate_model

    out, ref = [], {}
    for provider, precision in runtimes:
        sess = make_session(onnx_path, provider, precision, threads)
        entry = {"provider": provider, "precision": precision, "ran": f"{sess.provider} {sess.precision}",
                 "latency": _time(lambda s=sess.session: s.run(None, {"input": x}), repeats, warmup), "splits": {}}
        if (sess.provider, sess.precision) == (provider, precision):
            for split, samples in suites.items():
                if not samples:
                    continue
                m = evaluate_model(onnx_path, samples, card, threads, False, provider, precision)
                ref.setdefault(split, m)
                entry["splits"][split] = {"scenes": m["scenes"], "top1": m["grasp_accuracy"],
                                          "height_mae_mm": m["height_mae_mm"], "metrics": m,
                                          "parity": parity(ref[split], m)}
        out.append(entry)
    return out


def bench_model(name: str, models_dir: Path, data_dir: str | None, threads: int, repeats: int,
                warmup: int, seed: int, work_dir: Path, eval_scenes: int, ood_dirs: list[str] | None = None,
                runtimes=RUNTIMES) -> dict:
    card = json.loads((models_dir / f"{name}.json").read_text())
    onnx_path = models_dir / f"{name}.onnx"
    c = len(card["input"]["channels"])
    x = np.random.default_rng(seed).normal(0, 0.3, (1, c, 300, 300)).astype(np.float32)
    row: dict = {"model": name}
    # torch variants (only where torch is installed; the runtime does not need it)
    try:
        import torch

        from ..model.export import load_checkpoint

        torch.set_num_threads(threads)
        ckpt = models_dir / f"{name}.pt"
        if ckpt.exists():
            net = load_checkpoint(ckpt).eval()
        else:
            from ..model.doconv import fold_doconv
            from ..model.networks import build_model

            net = fold_doconv(build_model(name)).eval()
        xt = torch.from_numpy(x)

        def eager():
            with torch.no_grad():
                net(xt)

        def bf16():
            with torch.no_grad(), torch.autocast("cpu", dtype=torch.bfloat16):
                net(xt)

        row["torch-fp32"] = _time(eager, repeats, warmup)
        row["torch-bf16"] = _time(bf16, repeats, warmup)
    except ImportError:
        row["torch-fp32"] = row["torch-bf16"] = None
    loaded = _test_samples(data_dir, eval_scenes + 16, card)
    samples, calib = loaded[:eval_scenes], loaded[eval_scenes:]  # calibrate on scenes not scored
    suites = {"test": samples, **{Path(d).name: _test_samples(d, eval_scenes, card) for d in ood_dirs or ()}}
    row["runtimes"] = bench_runtimes(onnx_path, card, x, suites, threads, repeats, warmup, runtimes)
    row["ort-fp32"] = row["runtimes"][0]["latency"]  # the CPU provider in fp32
    # int8: quantise, time, and check accuracy against fp32 on the test split
    work_dir.mkdir(parents=True, exist_ok=True)
    q_path = quantize_int8(onnx_path, work_dir / f"{name}.int8.onnx", _calibration_inputs(card, calib, 16, seed))
    qs = make_session(q_path, "cpu", "fp32", threads).session
    row["ort-int8"] = _time(lambda: qs.run(None, {"input": x}), repeats, warmup)
    row["int8_accuracy"] = _int8_verdict(onnx_path, q_path, card, samples, threads)
    bf16 = next((r for r in row["runtimes"] if (r["provider"], r["precision"]) == ("openvino", "bf16")), None)
    ref = row["runtimes"][0]["splits"]
    row["runtime_record"] = (runtime_record({k: v["metrics"] for k, v in ref.items()},
                                            {k: v["metrics"] for k, v in bf16["splits"].items()},
                                            card.get("onnx_sha256", "")) if bf16 and bf16["splits"] else None)
    return row


def _int8_verdict(fp32: Path, int8: Path, card: dict, samples, threads: int) -> dict:
    """Top-1 grasp accuracy of fp32 vs int8 on the same test scenes (fsg eval's code)."""
    if not samples:
        return {"checked": False, "reason": "no test data given (--data)"}
    from ..train.evaluate import evaluate_model

    a = evaluate_model(fp32, samples, card, threads=threads, progress=False)["grasp_accuracy"]
    b = evaluate_model(int8, samples, card, threads=threads, progress=False)["grasp_accuracy"]
    return {"checked": True, "fp32": a, "int8": b, "accepted": bool(b >= a - 0.01), "scenes": len(samples)}


def run(models: list[str], models_dir: str, data_dir: str | None, threads: int = 2, repeats: int = 30,
        warmup: int = 5, seed: int = 0, json_path: str | None = None, eval_scenes: int = 100,
        work_dir: str = "bench-results/int8", ood_dirs: list[str] | None = None, update_cards: bool = False,
        provider: str | None = None, precision: str | None = None) -> dict:
    from tqdm import tqdm

    rows = []
    for name in tqdm(models, desc="bench model", unit="model"):
        rows.append(bench_model(name, Path(models_dir), data_dir, threads, repeats, warmup, seed,
                                Path(work_dir), eval_scenes, ood_dirs, select_runtimes(provider, precision)))
    table = [[r["model"]] + [f"{r[v]['median_ms']:.1f}" if r.get(v) else "n/a" for v in VARIANTS]
             + [_verdict_text(r["int8_accuracy"])] for r in rows]
    print_table(["model", *[f"{v} ms" for v in VARIANTS], "int8 accepted"], table)
    print_table(["model", "provider", "precision", "ran", "p50 ms", "p95 ms", "split", "top-1 %",
                 "d top-1 pts", "height MAE mm", "d MAE mm", "parity"], runtime_table(rows))
    result = {"threads": threads, "repeats": repeats, "seed": seed, "rows": rows,
              "parity_rule": {"top1_points": PARITY_TOP1_POINTS, "height_mae_mm": PARITY_HEIGHT_MM}}
    if update_cards:
        result["cards_written"] = write_cards(rows, Path(models_dir))
    if json_path:
        write_json(json_path, result)
    return result


def runtime_table(rows: list[dict]) -> list[list]:
    """Rows of the provider / precision table: one per model, runtime and split scored."""
    def f(v, fmt):
        return "-" if v is None else format(v, fmt)

    out = []
    for r in rows:
        for rt in r["runtimes"]:
            lat = rt["latency"]
            head = [r["model"], rt["provider"], rt["precision"], rt["ran"], f"{lat['median_ms']:.1f}",
                    f"{lat['p95_ms']:.1f}"]
            if not rt["splits"]:
                out.append(head + ["-", "-", "-", "-", "-", "unchecked"])
            for split, sp in rt["splits"].items():
                p = sp["parity"]
                out.append(head + [split, f(100 * sp["top1"], ".1f"), f(p["top1_delta_points"], "+.1f"),
                                   f(sp["height_mae_mm"], ".2f"), f(p["height_mae_delta_mm"], "+.2f"),
                                   "yes" if p["ok"] else "NO"])
    return out


def write_cards(rows: list[dict], models_dir: Path) -> list[str]:
    """Record each model's bf16 verdict in the `runtime` key of models_dir/<name>.json (only that key
    changes; the card is read again just before it is written). Returns the cards written."""
    written = []
    for r in rows:
        if r.get("runtime_record") is None:
            continue
        path = models_dir / f"{r['model']}.json"
        card = json.loads(path.read_text())
        card["runtime"] = r["runtime_record"]
        path.write_text(json.dumps(card, indent=2) + "\n")
        written.append(str(path))
    return written


def _verdict_text(v: dict) -> str:
    if not v.get("checked"):
        return "unchecked"
    return f"{'yes' if v['accepted'] else 'no'} ({v['fp32']:.3f} -> {v['int8']:.3f})"
