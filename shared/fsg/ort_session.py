"""onnxruntime sessions of the grasp networks: the one place that picks execution provider and precision.

`make_session(path, provider, precision, threads)` -> `OrtSession(session, provider, precision)`,
the provider and precision the session really runs on. Used by the service's model registry,
`fsg eval` and the benchmarks.

- provider `cpu`: onnxruntime's CPU execution provider, fp32 (bf16 is refused: it has no bf16 kernels
  for these networks).
- provider `openvino`: the OpenVINO execution provider (package `onnxruntime-openvino`) on `device`
  (default CPU); bf16 is the CPU plugin's INFERENCE_PRECISION_HINT (its `precision` option refuses
  BF16 on CPU). Precision `auto` = bf16 where the CPU has AMX or AVX-512 bf16 and the model's card
  does not record a failed bf16 parity check (`"runtime": {"bf16_parity": false}`), else fp32.
- provider `auto`: OpenVINO bf16 where the provider is installed, the CPU has AMX or AVX-512 bf16 and
  precision is not fp32 (and, for precision `auto`, the card's bf16 parity did not fail); else the CPU
  provider in fp32 (OpenVINO fp32 is not faster than the CPU provider on the 2-core development
  machine: 38 against 30 ms for fsg.onnx).

An OpenVINO bf16 session asked for on a CPU without native bf16 runs, and is reported, as fp32 (the CPU
plugin ignores the hint there: its maps equal the fp32 session's to 1e-5), with one warning. On such a
CPU (an AVX2-only AMD EPYC, 2 cores) OpenVINO fp32 took 0.85-0.89x the CPU provider's time for fsg.onnx;
`auto` keeps the CPU provider there all the same (on the Intel development machine it was the faster).

An OpenVINO session that cannot start (provider not installed, device absent, refused options)
falls back to the CPU provider in fp32 with one warning log line.
"""

from __future__ import annotations

import json
import logging
from pathlib import Path
from typing import Any, NamedTuple

log = logging.getLogger(__name__)

PROVIDERS = ("auto", "cpu", "openvino")
PRECISIONS = ("auto", "fp32", "bf16")
ORT_NAMES = {"cpu": "CPUExecutionProvider", "openvino": "OpenVINOExecutionProvider"}
BF16_FLAGS = ("amx_bf16", "avx512_bf16")


class OrtSession(NamedTuple):
    session: Any
    provider: str  # "cpu" | "openvino": what the session runs on
    precision: str  # "fp32" | "bf16"


def cpu_flags(cpuinfo: str | Path = "/proc/cpuinfo") -> frozenset[str]:
    """The CPU feature flags of /proc/cpuinfo (empty where there is none, e.g. macOS)."""
    try:
        text = Path(cpuinfo).read_text()
    except OSError:
        return frozenset()
    for line in text.splitlines():
        key, _, value = line.partition(":")
        if key.strip() in ("flags", "Features"):
            return frozenset(value.split())
    return frozenset()


def cpu_has_bf16(flags: frozenset[str] | None = None) -> bool:
    """True where the CPU computes bf16 natively (AMX or AVX-512 bf16)."""
    flags = cpu_flags() if flags is None else flags
    return any(f in flags for f in BF16_FLAGS)


def openvino_available() -> bool:
    import onnxruntime as ort

    return ORT_NAMES["openvino"] in ort.get_available_providers()


def card_bf16_parity(card: dict | None) -> bool | None:
    """The card's bf16 parity verdict (`runtime.bf16_parity`, written by `fsg bench model --write-cards`
    and `fsg release`); None when never checked or checked on other weights (`runtime.onnx_sha256`)."""
    card = card or {}
    rt = card.get("runtime") or {}
    if rt.get("bf16_parity") is None:
        return None
    if rt.get("onnx_sha256") and card.get("onnx_sha256") and rt["onnx_sha256"] != card["onnx_sha256"]:
        return None
    return bool(rt["bf16_parity"])


def check_choice(provider: str, precision: str) -> None:
    """ValueError naming the parameter for an unknown provider / precision or a bf16 CPU session."""
    if provider not in PROVIDERS:
        raise ValueError(f"provider: {provider!r} is not one of {', '.join(PROVIDERS)}")
    if precision not in PRECISIONS:
        raise ValueError(f"precision: {precision!r} is not one of {', '.join(PRECISIONS)}")
    if provider == "cpu" and precision == "bf16":
        raise ValueError("precision: bf16 needs provider openvino or auto (the CPU provider runs fp32 only)")


def resolve(provider: str = "auto", precision: str = "auto", bf16_parity: bool | None = None,
            flags: frozenset[str] | None = None, available: bool | None = None,
            device: str = "CPU") -> tuple[str, str]:
    """The (provider, precision) that `make_session` tries first, by the rules of the module docstring
    (bf16 asked for on OpenVINO's CPU device without native bf16: fp32, what the plugin computes there)."""
    check_choice(provider, precision)
    hw = cpu_has_bf16(flags)
    if provider == "cpu":
        return "cpu", "fp32"
    bf16_ok = hw or device.split(".")[0] != "CPU"
    if provider == "openvino":
        if precision == "auto":
            return "openvino", "bf16" if hw and bf16_parity is not False else "fp32"
        return "openvino", "fp32" if precision == "bf16" and not bf16_ok else precision
    if precision == "bf16":  # asked for: OpenVINO, or the CPU provider with a warning
        return "openvino", "bf16" if bf16_ok else "fp32"
    available = openvino_available() if available is None else available
    if available and precision == "auto" and hw and bf16_parity is not False:
        return "openvino", "bf16"
    return "cpu", "fp32"


def _options(threads: int) -> Any:
    import onnxruntime as ort

    so = ort.SessionOptions()
    so.intra_op_num_threads = int(threads)
    so.inter_op_num_threads = 1
    so.execution_mode = ort.ExecutionMode.ORT_SEQUENTIAL
    so.graph_optimization_level = ort.GraphOptimizationLevel.ORT_ENABLE_ALL
    so.log_severity_level = 3
    return so


def openvino_options(precision: str, threads: int = 0, device: str = "CPU", streams: int = 1) -> dict:
    """Provider options of the OpenVINO execution provider for `precision` (fp32 | bf16)."""
    hint = {"fp32": "f32", "bf16": "bf16"}[precision]
    opts = {"device_type": device, "precision": "ACCURACY", "num_streams": str(max(1, int(streams))),
            "load_config": json.dumps({device: {"INFERENCE_PRECISION_HINT": hint}})}
    if threads > 0:
        opts["num_of_threads"] = str(int(threads))
    return opts


def openvino_devices() -> list[str]:
    """The OpenVINO devices onnxruntime sees (CPU, GPU, NPU...); [] without the OpenVINO build."""
    if not openvino_available():
        return []
    from onnxruntime.capi import _pybind_state as C

    lister = getattr(C, "get_available_openvino_device_ids", None)
    return list(lister()) if lister else []


def _openvino_unavailable(device: str) -> str | None:
    """Why an OpenVINO session on `device` cannot start, or None when it may."""
    if not openvino_available():
        return "the OpenVINO provider is not installed (package onnxruntime-openvino)"
    devices = openvino_devices()
    if devices and device.split(".")[0] not in {d.split(".")[0] for d in devices}:
        return f"OpenVINO device {device!r} is not available (available: {', '.join(devices)})"
    return None


def make_session(path: str | Path, provider: str = "auto", precision: str = "auto", threads: int = 0, *,
                 bf16_parity: bool | None = None, device: str = "CPU", streams: int = 1,
                 options: dict | None = None) -> OrtSession:
    """An onnxruntime session of `path` on `provider` / `precision` (auto | cpu | openvino, auto | fp32 |
    bf16); `threads` 0 = the runtime's default; `streams`: OpenVINO inference streams (parallel
    requests on one session); `options`: further OpenVINO provider options (e.g. cache_dir). Falls
    back to the CPU provider, fp32, with one warning."""
    import onnxruntime as ort

    prov, prec = resolve(provider, precision, bf16_parity, device=device)
    if precision == "bf16" and prec == "fp32":  # asked for, but OpenVINO's CPU plugin would compute fp32
        log.warning("%s: this CPU has no native bf16 (AMX or AVX-512 bf16): OpenVINO runs it in fp32",
                    Path(path).name)
    so = _options(threads)
    if prov == "openvino":
        reason = _openvino_unavailable(device)
        if reason is None:
            try:
                sess = ort.InferenceSession(str(path), sess_options=so, providers=[
                    (ORT_NAMES["openvino"], {**openvino_options(prec, threads, device, streams), **(options or {})})])
                if ORT_NAMES["openvino"] in sess.get_providers():
                    return OrtSession(sess, "openvino", prec)
                reason = "onnxruntime could not create it (its log above says why)"
            except Exception as exc:  # noqa: BLE001 - any failure of the provider falls back
                reason = f"{type(exc).__name__}: {exc}"
        log.warning("%s: OpenVINO %s session failed, using the CPU provider in fp32: %s", Path(path).name,
                    prec, reason)
    sess = ort.InferenceSession(str(path), sess_options=so, providers=[ORT_NAMES["cpu"]])
    return OrtSession(sess, "cpu", "fp32")


def add_runtime_args(parser, provider_default: str | None = "auto", precision_default: str | None = "auto",
                     env: bool = False) -> None:
    """--provider / --precision of the CLI commands that run a network (`env`: the flags override FSG_*)."""
    where = " (env FSG_PROVIDER)" if env else ""
    parser.add_argument("--provider", choices=PROVIDERS, default=provider_default,
                        help=f"onnxruntime execution provider{where}; auto = OpenVINO bf16 on AMX / AVX-512 "
                             "bf16 CPUs where installed, else the CPU provider")
    parser.add_argument("--precision", choices=PRECISIONS, default=precision_default,
                        help=f"network precision{' (env FSG_PRECISION)' if env else ''}; bf16 needs OpenVINO")
