"""Execution providers in the service: what /v1/models, /readyz and /metrics report, a provider that cannot
start (CPU provider, still ready), a card whose bf16 parity failed, settings errors, and the packaging
(exactly one onnxruntime build in the venv, and it imports)."""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
import tomllib
from importlib import metadata

import httpx
import pytest
from fsg.ort_session import cpu_has_bf16, openvino_available, openvino_devices, resolve
from packaging.requirements import Requirement

from .helpers import REPO, files_for, metric

ORT_BUILDS = ("onnxruntime", "onnxruntime-openvino")


def test_the_venv_has_exactly_one_onnxruntime_build_and_it_imports():
    installed = []
    for name in ORT_BUILDS:
        try:
            installed.append((name, metadata.version(name)))
        except metadata.PackageNotFoundError:
            pass
    assert len(installed) == 1, f"both onnxruntime builds installed (they share one module): {installed}"
    deps = tomllib.loads((REPO / "pyproject.toml").read_text())["project"]["dependencies"]
    (want,) = [r.name for r in map(Requirement, deps)
               if r.name in ORT_BUILDS and (r.marker is None or r.marker.evaluate())]
    (name, version), = installed
    assert name == want  # the build pyproject.toml's markers choose for this platform
    import onnxruntime as ort

    assert ort.__version__ == version and "CPUExecutionProvider" in ort.get_available_providers()
    assert ("OpenVINOExecutionProvider" in ort.get_available_providers()) == (name == "onnxruntime-openvino")


def test_models_report_the_provider_and_precision_they_run_on(client, scene):
    want = dict(zip(("provider", "precision"), resolve("auto", "auto"), strict=True))  # the default settings
    models = client.get("/v1/models").json()["models"]
    assert models and all({k: m[k] for k in want} == want for m in models), models
    ready = client.get("/readyz").json()["models"]
    assert all({k: m[k] for k in want} == want for m in ready.values()), ready
    assert client.post("/grasp", params={"model": "fsg"},
                       files=files_for(scene["rgb_png"], scene["depth_png"], scene["camera"])).status_code == 200
    assert metric(client.get("/metrics").text, "fsg_model_inference_seconds_count", model="fsg", **want) >= 1


def test_a_provider_that_cannot_start_gives_the_cpu_provider_and_stays_ready(make_server, scene):
    absent = next(d for d in ("NPU", "GPU", "HDDL") if d not in openvino_devices())
    srv = make_server(models=["ggcnn2-depth"], provider="openvino", precision="bf16", openvino_device=absent)
    assert httpx.get(srv.url + "/readyz", timeout=10).json()["ready"] is True
    (m,) = httpx.get(srv.url + "/v1/models", timeout=10).json()["models"]
    assert (m["provider"], m["precision"]) == ("cpu", "fp32")
    r = httpx.post(srv.url + "/grasp", params={"model": "ggcnn2-depth"}, timeout=30,
                   files=files_for(scene["rgb_png"], scene["depth_png"], scene["camera"]))
    assert r.status_code == 200, r.text
    srv.stop()


@pytest.mark.skipif(not (openvino_available() and cpu_has_bf16()), reason="auto is CPU fp32 here anyway")
def test_auto_keeps_a_model_that_failed_bf16_parity_on_fp32(make_server, models_dir, tmp_path):
    for name in ("ggcnn2-depth", "ggcnn2-rgbd"):
        shutil.copy(models_dir / f"{name}.onnx", tmp_path / f"{name}.onnx")
        card = json.loads((models_dir / f"{name}.json").read_text())
        card["runtime"] = {"bf16_parity": name == "ggcnn2-rgbd", "onnx_sha256": card["onnx_sha256"]}
        (tmp_path / f"{name}.json").write_text(json.dumps(card))
    srv = make_server(models_dir=tmp_path)
    got = {m["name"]: (m["provider"], m["precision"]) for m in httpx.get(srv.url + "/v1/models").json()["models"]}
    assert got == {"ggcnn2-depth": ("cpu", "fp32"), "ggcnn2-rgbd": ("openvino", "bf16")}
    srv.stop()


@pytest.mark.parametrize("env, named", [({"FSG_PROVIDER": "gpu"}, "FSG_PROVIDER"),
                                        ({"FSG_PRECISION": "fp16"}, "FSG_PRECISION"),
                                        ({"FSG_PROVIDER": "cpu", "FSG_PRECISION": "bf16"}, "FSG_PRECISION")])
def test_bad_runtime_settings_name_the_variable(monkeypatch, env, named):
    from fsg_inference.settings import Settings, settings_error
    from pydantic import ValidationError

    for k, v in env.items():
        monkeypatch.setenv(k, v)
    with pytest.raises(ValidationError) as exc:
        Settings()
    assert settings_error(exc.value).startswith(f"{named}: ")


def test_fsg_serve_refuses_a_bf16_cpu_session_naming_the_setting():
    r = subprocess.run([sys.executable, "-m", "fsg.cli", "serve", "--provider", "cpu", "--precision", "bf16"],
                       capture_output=True, text=True, timeout=60)
    assert r.returncode != 0 and "FSG_PRECISION: bf16 needs provider openvino or auto" in r.stderr, r.stderr


def test_the_card_s_colour_normalisation_is_what_the_service_applies(make_server, models_dir, tmp_path, scene):
    """A model whose card asks for a colour normalisation the core does not have is not loaded (its
    error names the card field) rather than failing on every request; a standardised card loads and
    its answers differ from the same network's under GG-CNN's mean (the card's choice is applied)."""
    from fsg_inference.model_registry import ModelLoadError, ModelRegistry

    dirs = {rgb: tmp_path / rgb for rgb in ("zscore", "standardise", "scale_1_255_subtract_mean")}
    for rgb, d in dirs.items():
        d.mkdir()
        shutil.copy(models_dir / "fsg.onnx", d / "fsg.onnx")
        card = json.loads((models_dir / "fsg.json").read_text())
        card["input"]["normalisation"]["rgb"] = rgb
        (d / "fsg.json").write_text(json.dumps(card))
    reg = ModelRegistry(dirs["zscore"], intra_op_threads=1, warmup_runs=1, provider="cpu", precision="fp32")
    with pytest.raises(ModelLoadError, match=r"input\.normalisation\.rgb 'zscore'"):
        reg.load_one("fsg")
    quality = {}  # the ranked grasps (a random network: pose, angle, width and height read from its maps)
    for rgb in ("standardise", "scale_1_255_subtract_mean"):
        srv = make_server(models_dir=dirs[rgb], models=["fsg"])
        r = httpx.post(srv.url + "/grasp", params={"model": "fsg"}, timeout=30,
                       files=files_for(scene["rgb_png"], scene["depth_png"], scene["camera"]))
        assert r.status_code == 200, r.text
        quality[rgb] = r.json()["grasps"]
        srv.stop()
    assert quality["standardise"] != quality["scale_1_255_subtract_mean"]
