"""fsg.ort_session: provider / precision selection, CPU capability detection, the card's bf16 verdict, and
sessions on the shipped models that fall back to the CPU provider when OpenVINO cannot start (real
onnxruntime failures: an absent OpenVINO device, refused provider options)."""

from __future__ import annotations

import logging
from pathlib import Path

import numpy as np
import pytest
from fsg.bench.model_bench import parity
from fsg.ort_session import (
    card_bf16_parity,
    cpu_flags,
    cpu_has_bf16,
    make_session,
    openvino_available,
    openvino_devices,
    resolve,
)

MODELS = Path(__file__).resolve().parents[2] / "models"
AMX = frozenset({"avx512f", "amx_tile", "amx_bf16"})
AVX512_BF16 = frozenset({"avx512f", "avx512_bf16"})
PLAIN = frozenset({"sse4_2", "avx2"})


def absent_openvino_device() -> str:
    """An OpenVINO device name this machine lacks (a real reason for OpenVINO not to start)."""
    return next(d for d in ("NPU", "GPU", "HDDL") if d not in openvino_devices())


def test_cpu_flags_from_cpuinfo(tmp_path):
    info = tmp_path / "cpuinfo"
    info.write_text("processor\t: 0\nvendor_id\t: GenuineIntel\nflags\t\t: fpu avx2 avx512f amx_bf16 amx_tile\n\n"
                    "processor\t: 1\nflags\t\t: fpu avx2 avx512f amx_bf16 amx_tile\n")
    flags = cpu_flags(info)
    assert {"amx_bf16", "avx512f"} <= flags and cpu_has_bf16(flags)
    assert cpu_has_bf16(AVX512_BF16) and not cpu_has_bf16(PLAIN)
    assert cpu_flags(tmp_path / "absent") == frozenset()  # no /proc/cpuinfo (macOS): no bf16 claimed


@pytest.mark.parametrize("provider, precision, parity_ok, flags, available, want", [
    ("auto", "auto", None, AMX, True, ("openvino", "bf16")),
    ("auto", "auto", True, AVX512_BF16, True, ("openvino", "bf16")),
    ("auto", "auto", None, PLAIN, True, ("cpu", "fp32")),  # no bf16 hardware
    ("auto", "auto", None, AMX, False, ("cpu", "fp32")),  # OpenVINO not installed
    ("auto", "auto", False, AMX, True, ("cpu", "fp32")),  # the card says bf16 failed parity
    ("auto", "fp32", None, AMX, True, ("cpu", "fp32")),
    ("auto", "bf16", False, AMX, True, ("openvino", "bf16")),  # asked for explicitly
    ("cpu", "auto", None, AMX, True, ("cpu", "fp32")),
    ("openvino", "auto", None, AMX, True, ("openvino", "bf16")),
    ("openvino", "auto", False, AMX, True, ("openvino", "fp32")),
    ("openvino", "auto", None, PLAIN, True, ("openvino", "fp32")),
    ("openvino", "fp32", None, AMX, True, ("openvino", "fp32")),
    ("openvino", "bf16", None, PLAIN, True, ("openvino", "fp32")),  # the CPU plugin computes fp32 there
    ("auto", "bf16", None, PLAIN, True, ("openvino", "fp32")),
])
def test_resolve_rules(provider, precision, parity_ok, flags, available, want):
    assert resolve(provider, precision, parity_ok, flags, available) == want


def test_resolve_keeps_bf16_asked_for_on_another_openvino_device():
    assert resolve("openvino", "bf16", None, PLAIN, True, device="GPU.0") == ("openvino", "bf16")


@pytest.mark.parametrize("provider, precision, names", [
    ("gpu", "auto", "provider"), ("auto", "fp16", "precision"), ("cpu", "bf16", "precision")])
def test_bad_choices_name_the_parameter(provider, precision, names):
    with pytest.raises(ValueError, match=f"^{names}: "):
        resolve(provider, precision)


def test_card_bf16_verdict_only_for_the_weights_it_was_measured_on():
    assert card_bf16_parity({}) is None and card_bf16_parity(None) is None
    card = {"onnx_sha256": "ab" * 32, "runtime": {"bf16_parity": False, "onnx_sha256": "ab" * 32}}
    assert card_bf16_parity(card) is False
    assert card_bf16_parity({**card, "onnx_sha256": "cd" * 32}) is None  # retrained since: unknown
    assert card_bf16_parity({"runtime": {"bf16_parity": True}}) is True


def test_parity_rule_one_point_and_half_a_millimetre():
    ref = {"grasp_accuracy": 0.95, "height_mae_mm": 11.0}
    assert parity(ref, {"grasp_accuracy": 0.94, "height_mae_mm": 11.5})["ok"]
    assert not parity(ref, {"grasp_accuracy": 0.935, "height_mae_mm": 11.0})["ok"]
    assert not parity(ref, {"grasp_accuracy": 0.95, "height_mae_mm": 11.6})["ok"]
    assert parity(ref, {"grasp_accuracy": 0.99, "height_mae_mm": 10.0})["ok"]  # better is no failure
    assert parity({"grasp_accuracy": 0.5, "height_mae_mm": None},
                  {"grasp_accuracy": 0.5, "height_mae_mm": None}) == {
        "top1_delta_points": 0.0, "height_mae_delta_mm": None, "ok": True}


def _one_warning(fn):
    """fn()'s result and the warnings fsg.ort_session logged meanwhile (its own handler: the service's
    setup_logging may have stopped propagation to the root logger)."""
    records: list[logging.LogRecord] = []
    handler = logging.Handler(logging.WARNING)
    handler.emit = records.append
    lg = logging.getLogger("fsg.ort_session")
    lg.addHandler(handler)
    try:
        return fn(), records
    finally:
        lg.removeHandler(handler)


def _runs(sess) -> None:
    x = np.zeros((1, 1, 300, 300), np.float32)
    outs = sess.run(None, {"input": x})
    assert outs[0].shape == (1, 1, 300, 300)


def test_openvino_on_an_absent_device_falls_back_to_cpu_with_one_warning():
    dev = absent_openvino_device()
    (sess, provider, precision), warns = _one_warning(lambda: make_session(
        MODELS / "ggcnn2-depth.onnx", "openvino", "bf16", 1, device=dev))
    assert (provider, precision) == ("cpu", "fp32") and sess.get_providers() == ["CPUExecutionProvider"]
    assert len(warns) == 1 and "CPU provider" in warns[0].getMessage()
    _runs(sess)


@pytest.mark.skipif(not openvino_available(), reason="the OpenVINO build of onnxruntime is not installed here")
def test_openvino_options_it_refuses_fall_back_to_cpu_with_one_warning():
    (sess, provider, precision), warns = _one_warning(lambda: make_session(
        MODELS / "ggcnn2-depth.onnx", "openvino", "fp32", 1, options={"load_config": "{not json"}))
    assert (provider, precision) == ("cpu", "fp32") and "OpenVINOExecutionProvider" not in sess.get_providers()
    assert len(warns) == 1 and "could not create" in warns[0].getMessage()
    _runs(sess)


@pytest.mark.skipif(not (openvino_available() and cpu_has_bf16()), reason="needs OpenVINO and a bf16 CPU")
def test_auto_runs_openvino_bf16_close_to_cpu_fp32():
    path = MODELS / "ggcnn2-depth.onnx"
    x = np.random.default_rng(0).normal(0, 0.3, (1, 1, 300, 300)).astype(np.float32)
    ref = make_session(path, "cpu", "fp32", 1).session.run(None, {"input": x})
    sess, provider, precision = make_session(path, "auto", "auto", 1)
    assert (provider, precision) == ("openvino", "bf16")
    assert sess.get_providers()[0] == "OpenVINOExecutionProvider"
    got = sess.run(None, {"input": x})
    assert max(float(np.abs(a - b).max()) for a, b in zip(got, ref)) < 0.1  # bf16, not another network


@pytest.mark.skipif(not openvino_available(), reason="the OpenVINO build of onnxruntime is not installed here")
def test_openvino_bf16_without_native_bf16_runs_and_reports_fp32(monkeypatch):
    """On a CPU without AMX / AVX-512 bf16 the CPU plugin ignores the bf16 hint: the session says fp32."""
    monkeypatch.setattr("fsg.ort_session.cpu_flags", lambda *a: PLAIN)
    path = MODELS / "ggcnn2-depth.onnx"
    (sess, provider, precision), warns = _one_warning(lambda: make_session(path, "openvino", "bf16", 1))
    assert (provider, precision) == ("openvino", "fp32") and sess.get_providers()[0] == "OpenVINOExecutionProvider"
    assert len(warns) == 1 and "no native bf16" in warns[0].getMessage()
    x = np.random.default_rng(1).normal(0, 0.3, (1, 1, 300, 300)).astype(np.float32)
    ref = make_session(path, "cpu", "fp32", 1).session.run(None, {"input": x})
    got = sess.run(None, {"input": x})
    assert max(float(np.abs(a - b).max()) for a, b in zip(got, ref)) < 1e-3  # fp32 both
