"""onnxruntime session registry: one session per model, created once and warmed up.

A model is `models/<name>.onnx` with its card `models/<name>.json`:
  {"name", "version", "onnx_sha256", "input": {"size", "channels", "normalisation"},
   "output": {"width_scale_px", "height_scale_m"}, "postprocess": {...}}
The ONNX contract (fsg.model.export): input "input" (N, C, S, S) float32, outputs "quality",
"cos2", "sin2", "width" (+ "height"), each (N, 1, S, S). Execution provider and precision:
fsg.ort_session (the card's `runtime.bf16_parity` keeps `auto` off bf16 for a model that failed it).
"""

from __future__ import annotations

import json
import logging
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from fsg.digest import sha256_file
from fsg.ort_session import card_bf16_parity, make_session
from fsg.preprocess import RGB_NORMALISATIONS, rgb_normalisation

log = logging.getLogger(__name__)
REQUIRED_OUTPUTS = ("quality", "cos2", "sin2", "width")


class ModelLoadError(RuntimeError):
    pass


@dataclass
class ModelCard:
    """The parts of a model card the service uses; `raw` is the whole JSON (served at /v1/models)."""

    name: str
    version: str
    sha256: str
    input: dict
    output: dict
    postprocess: dict
    raw: dict = field(repr=False)

    @property
    def channels(self) -> list[str]:
        return list(self.input.get("channels", ["depth", "r", "g", "b"]))

    @property
    def size(self) -> int:
        return int(self.input.get("size", 300))

    @property
    def needs_rgb(self) -> bool:
        return any(c in ("r", "g", "b") for c in self.channels)

    @classmethod
    def load(cls, path: Path, name: str) -> ModelCard:
        try:
            raw = json.loads(path.read_text())
        except (OSError, ValueError) as exc:
            raise ModelLoadError(f"model card {path}: {exc}") from None
        if not isinstance(raw, dict):
            raise ModelLoadError(f"model card {path}: not a JSON object")
        return cls(name=str(raw.get("name", name)), version=str(raw.get("version", "0")),
                   sha256=str(raw.get("onnx_sha256", "")), input=dict(raw.get("input") or {}),
                   output=dict(raw.get("output") or {}), postprocess=dict(raw.get("postprocess") or {}), raw=raw)


class LoadedModel:
    """A warmed onnxruntime session and its card; `run` is thread-safe (onnxruntime sessions are).
    `provider` / `precision`: what the session runs on (fsg.ort_session)."""

    def __init__(self, card: ModelCard, session, path: Path, provider: str = "cpu", precision: str = "fp32"):
        self.card = card
        self.session = session
        self.path = path
        self.provider = provider
        self.precision = precision
        self.output_names = [o.name for o in session.get_outputs()]
        self.warm = False

    def run(self, net_input: np.ndarray) -> dict[str, np.ndarray]:
        """(C, S, S) float32 -> {output name: (S, S) float32 map}."""
        x = net_input[None] if net_input.ndim == 3 else net_input
        if x.dtype != np.float32 or not x.flags.c_contiguous:
            x = np.ascontiguousarray(x, dtype=np.float32)
        outs = self.session.run(self.output_names, {"input": x})
        return {n: o[0, 0] for n, o in zip(self.output_names, outs, strict=True)}

    def warmup(self, runs: int) -> float:
        """Run `runs` inferences on zeros; returns the last one's time (s)."""
        x = np.zeros((len(self.card.channels), self.card.size, self.card.size), np.float32)
        dt = 0.0
        for _ in range(runs):
            t = time.perf_counter()
            self.run(x)
            dt = time.perf_counter() - t
        self.warm = True
        return dt


class ModelRegistry:
    """Loads every requested model of `models_dir` once; `ready` when all are loaded and warm."""

    def __init__(self, models_dir: Path, names: list[str] | None = None, intra_op_threads: int = 0,
                 verify_sha256: bool = True, warmup_runs: int = 2, provider: str = "auto",
                 precision: str = "auto", openvino_device: str = "CPU", openvino_streams: int = 1):
        self.models_dir = Path(models_dir)
        self.names = list(names or [])
        self.intra_op_threads = intra_op_threads
        self.provider, self.precision = provider, precision
        self.openvino_device, self.openvino_streams = openvino_device, openvino_streams
        self.verify_sha256 = verify_sha256
        self.warmup_runs = warmup_runs
        self.models: dict[str, LoadedModel] = {}
        self.errors: dict[str, str] = {}
        self.loaded = threading.Event()

    def discover(self) -> list[str]:
        if self.names:
            return self.names
        return sorted(p.stem for p in self.models_dir.glob("*.json") if p.with_suffix(".onnx").exists())

    def load_one(self, name: str) -> LoadedModel:
        onnx_path = self.models_dir / f"{name}.onnx"
        card_path = self.models_dir / f"{name}.json"
        if not onnx_path.exists() or not card_path.exists():
            raise ModelLoadError(f"model {name!r}: need {onnx_path} and {card_path}")
        card = ModelCard.load(card_path, name)
        try:
            if card.needs_rgb:
                rgb_normalisation(card.input)
        except KeyError as exc:
            raise ModelLoadError(f"model {name!r}: card input.{exc.args[0]} is not one of "
                                 f"{list(RGB_NORMALISATIONS)}") from None
        digest = sha256_file(onnx_path)
        if card.sha256 and card.sha256 != digest:
            if self.verify_sha256:
                raise ModelLoadError(f"model {name!r}: {onnx_path} sha256 {digest[:12]}... differs from "
                                     f"the card's onnx_sha256 {card.sha256[:12]}...")
            log.warning("model %s: sha256 differs from its card", name)
        card.sha256 = digest
        parity = card_bf16_parity({**card.raw, "onnx_sha256": digest})  # a verdict of this very file only
        sess, provider, precision = make_session(onnx_path, self.provider, self.precision, self.intra_op_threads,
                                                 bf16_parity=parity, device=self.openvino_device,
                                                 streams=self.openvino_streams)
        inputs = sess.get_inputs()
        if len(inputs) != 1 or inputs[0].name != "input":
            raise ModelLoadError(f"model {name!r}: expected one input named 'input'")
        shape = inputs[0].shape
        if len(shape) != 4 or (isinstance(shape[1], int) and shape[1] != len(card.channels)):
            raise ModelLoadError(f"model {name!r}: input shape {shape} does not match card channels {card.channels}")
        outs = {o.name for o in sess.get_outputs()}
        missing = [o for o in REQUIRED_OUTPUTS if o not in outs]
        if missing:
            raise ModelLoadError(f"model {name!r}: outputs {missing} missing")
        return LoadedModel(card, sess, onnx_path, provider, precision)

    def load_all(self) -> None:
        """Load and warm every model (errors are kept per model; `ready` stays false if any failed)."""
        for name in self.discover():
            try:
                t = time.perf_counter()
                m = self.load_one(name)
                last = m.warmup(self.warmup_runs)
                self.models[name] = m
                log.info("model loaded", extra={"model": name, "load_s": round(time.perf_counter() - t, 3),
                                                "provider": m.provider, "precision": m.precision,
                                                "warm_inference_ms": round(last * 1000, 2)})
            except Exception as exc:  # noqa: BLE001 - reported by /readyz
                self.errors[name] = str(exc)
                log.error("model %s failed to load: %s", name, exc)
        self.loaded.set()

    @property
    def ready(self) -> bool:
        return (self.loaded.is_set() and not self.errors and bool(self.models)
                and all(m.warm for m in self.models.values()))

    def get(self, name: str) -> LoadedModel | None:
        return self.models.get(name)

    def close(self) -> None:
        self.models.clear()
