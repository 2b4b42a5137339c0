"""`fsg bench model`: inference time per model and runtime, all in one run.

Variants: torch eager fp32, torch eager bf16 autocast, onnxruntime fp32 (the shipped file) and
onnxruntime int8 (static QDQ quantisation calibrated on real test inputs). The int8 variant is
accepted only if its top-1 grasp accuracy on the test split stays within 1 point of fp32
(`accuracy_tolerance`); the verdict is part of the result. Times are per single 300 x 300
image (batch 1), milliseconds, median and p90 over `repeats` after `warmup` runs.
"""

from __future__ import annotations

import json
import statistics
import time
from pathlib import Path

import numpy as np

from .report import print_table, write_json

VARIANTS = ("torch-fp32", "torch-bf16", "ort-fp32", "ort-int8")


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
            "min_ms": round(ts[0], 3)}


def _test_samples(data_dir: str | None, n: int):
    """Pre-processed test samples (fsg.train.datasets, the service's pre-processing), or []."""
    if not data_dir:
        return []
    from ..train.datasets import load_samples

    return load_samples(data_dir, limit=n)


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


def _ort_session(path: Path, threads: int):
    import onnxruntime as ort

    so = ort.SessionOptions()
    so.intra_op_num_threads = threads
    so.inter_op_num_threads = 1
    return ort.InferenceSession(str(path), so, providers=["CPUExecutionProvider"])


def bench_model(name: str, models_dir: Path, data_dir: str | None, threads: int, repeats: int,
                warmup: int, seed: int, work_dir: Path, eval_scenes: int) -> dict:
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
    sess = _ort_session(onnx_path, threads)
    row["ort-fp32"] = _time(lambda: sess.run(None, {"input": x}), repeats, warmup)
    # int8: quantise, time, and check accuracy against fp32 on the test split
    work_dir.mkdir(parents=True, exist_ok=True)
    loaded = _test_samples(data_dir, eval_scenes + 16)
    samples, calib = loaded[:eval_scenes], loaded[eval_scenes:]  # calibrate on scenes not scored
    q_path = quantize_int8(onnx_path, work_dir / f"{name}.int8.onnx", _calibration_inputs(card, calib, 16, seed))
    qs = _ort_session(q_path, threads)
    row["ort-int8"] = _time(lambda: qs.run(None, {"input": x}), repeats, warmup)
    row["int8_accuracy"] = _int8_verdict(onnx_path, q_path, card, samples, threads)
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
        work_dir: str = "bench-results/int8") -> dict:
    from tqdm import tqdm

    rows = []
    for name in tqdm(models, desc="bench model", unit="model"):
        rows.append(bench_model(name, Path(models_dir), data_dir, threads, repeats, warmup, seed,
                                Path(work_dir), eval_scenes))
    table = [[r["model"]] + [f"{r[v]['median_ms']:.1f}" if r.get(v) else "n/a" for v in VARIANTS]
             + [_verdict_text(r["int8_accuracy"])] for r in rows]
    print_table(["model", *[f"{v} ms" for v in VARIANTS], "int8 accepted"], table)
    result = {"threads": threads, "repeats": repeats, "seed": seed, "rows": rows}
    if json_path:
        write_json(json_path, result)
    return result


def _verdict_text(v: dict) -> str:
    if not v.get("checked"):
        return "unchecked"
    return f"{'yes' if v['accepted'] else 'no'} ({v['fp32']:.3f} -> {v['int8']:.3f})"
