"""`fsg release` end to end on a tiny Cornell-format dataset: ONNX + a complete model card."""

import json

import cv2
import numpy as np
from fsg.cli import main


def _write_cornell(d, n, seed):
    rng = np.random.default_rng(seed)
    d.mkdir(parents=True)
    for i in range(n):
        rgb = np.full((480, 640, 3), 80, np.uint8)
        depth = np.full((480, 640), 0.7, np.float32)
        x, y = int(rng.integers(280, 360)), int(rng.integers(200, 280))
        rgb[y - 10:y + 10, x - 30:x + 30] = (200, 50, 50)
        depth[y - 10:y + 10, x - 30:x + 30] = 0.66
        cv2.imwrite(str(d / f"pcd{i:04d}r.png"), rgb)
        cv2.imwrite(str(d / f"pcd{i:04d}d.tiff"), depth)
        (d / f"pcd{i:04d}cpos.txt").write_text(f"{x} {y - 15}\n{x} {y + 15}\n{x + 8} {y + 15}\n{x + 8} {y - 15}\n")


def test_release_writes_onnx_and_card(tmp_path, capsys):
    _write_cornell(tmp_path / "train", 5, 0)
    _write_cornell(tmp_path / "test", 2, 1)
    rc = main(["release", "--model", "ggcnn2-rgbd", "--train", str(tmp_path / "train"), "--test",
               str(tmp_path / "test"), "--models", str(tmp_path / "models"), "--runs", str(tmp_path / "runs"),
               "--epochs", "1", "--train-crop", "64", "--threads", "1"])
    assert rc == 0
    card = json.loads((tmp_path / "models" / "ggcnn2-rgbd.json").read_text())
    for key in ("name", "version", "architecture", "input", "output", "postprocess", "training", "metrics",
                "onnx_sha256", "command"):
        assert key in card, key
    assert card["input"]["channels"] == ["depth", "r", "g", "b"]
    assert card["output"]["maps"] == ["quality", "cos2", "sin2", "width"]
    assert 0.0 <= card["metrics"]["grasp_accuracy"] <= 1.0 and card["metrics"]["scenes"] == 2
    assert max(card["parity_max_abs"]["real"].values()) < 1e-4
    from fsg.digest import sha256_file

    assert card["onnx_sha256"] == sha256_file(tmp_path / "models" / "ggcnn2-rgbd.onnx")
    assert "model ggcnn2-rgbd" in capsys.readouterr().out
    # eval CLI on the produced model writes JSON
    rc = main(["eval", "--model", str(tmp_path / "models" / "ggcnn2-rgbd.onnx"), "--data", str(tmp_path / "test"),
               "--json", str(tmp_path / "m.json"), "--threads", "1"])
    assert rc == 0 and json.loads((tmp_path / "m.json").read_text())["scenes"] == 2


def test_release_fsg_resume_card_records_sigma_output_and_stop(tmp_path):
    """fsg release for 1 epoch, then --resume to 2: the card has the height_logvar output and its
    decoder key, parity on it, the stop reason and both commands."""
    _write_cornell(tmp_path / "train", 5, 0)
    _write_cornell(tmp_path / "test", 1, 1)
    args = ["release", "--model", "fsg", "--train", str(tmp_path / "train"), "--test", str(tmp_path / "test"),
            "--models", str(tmp_path / "models"), "--runs", str(tmp_path / "runs"), "--train-crop", "48",
            "--threads", "1", "--height-weight", "10", "--no-doconv", "--lr", "1e-3",
            "--glass-erase", "0.5", "--autocast", "fp32"]  # the shipped recipe's options, as fsg train's
    assert main([*args, "--epochs", "1", "--rgb-norm", "standardise"]) == 0
    card = json.loads((tmp_path / "models" / "fsg.json").read_text())
    hp = card["training"]["hyperparameters"]
    assert hp["rgb_norm"] == "standardise" and card["input"]["normalisation"]["rgb"] == "standardise"
    assert (hp["doconv"], hp["lr"], hp["glass_erase_p"], hp["bf16"]) == (False, 1e-3, 0.5, False)
    assert card["training"]["autocast"] == "fp32" and card["architecture"]["doconv_in_training"] is False
    assert card["output"]["maps"][-1] == "height_logvar" and card["output"]["height_sigma"] == "logvar_normalised"
    assert card["parity_max_abs"]["real"]["height_logvar"] < 1e-4
    assert card["training"]["stop_reason"] == "epoch_limit" and card["training"]["epochs"] == 1
    assert card["training"]["hyperparameters"]["height_loss_weight"] == 10.0
    assert main([*args[:-2], "--epochs", "2", "--resume", "--rgb-norm", "standardise"]) == 0  # autocast auto: fp32
    card = json.loads((tmp_path / "models" / "fsg.json").read_text())
    t = card["training"]
    assert t["epochs"] == 2 and t["stop_reason"] == "epoch_limit" and t["command"].count(" && ") == 1  # both sessions
    hist = json.loads((tmp_path / "runs" / "fsg" / "history.json").read_text())
    assert [h["session"] for h in hist] == [0, 1] and "height_nll" in hist[-1]["val"]


def test_release_skip_train_refuses_an_unfinished_run(tmp_path):
    """--skip-train on a run without summary.json (still training, or killed) is an error, and
    neither trains nor touches the run's checkpoint."""
    _write_cornell(tmp_path / "test", 1, 1)
    run = tmp_path / "runs" / "ggcnn2-rgbd"
    run.mkdir(parents=True)
    (run / "last.pt").write_bytes(b"a checkpoint in progress")
    import pytest

    with pytest.raises(SystemExit, match="no summary.json"):
        main(["release", "--model", "ggcnn2-rgbd", "--train", str(tmp_path / "test"), "--test", str(tmp_path / "test"),
              "--models", str(tmp_path / "models"), "--runs", str(tmp_path / "runs"), "--skip-train"])
    assert sorted(p.name for p in run.iterdir()) == ["last.pt"]
    assert (run / "last.pt").read_bytes() == b"a checkpoint in progress"


def test_command_log_lists_a_killed_session(tmp_path):
    """Each invocation logs its command when it starts: a session killed before its summary.json
    still appears in the resumed run's command."""
    from fsg.train.checkpoints import record_command

    out = tmp_path / "run"
    assert record_command(out, "fsg train --threads 2", resume=False) == "fsg train --threads 2"
    # (killed here: no summary.json)
    whole = record_command(out, "fsg train --threads 1 --resume", resume=True)
    assert whole == "fsg train --threads 2 && fsg train --threads 1 --resume"
    assert record_command(out, "fsg train --resume", resume=True).count(" && ") == 2
    assert record_command(out, "fsg train --fresh", resume=False) == "fsg train --fresh"  # a new run starts anew
    # a run from before the log: its summary's command comes first
    old = tmp_path / "old"
    old.mkdir()
    (old / "summary.json").write_text(json.dumps({"command": "fsg train --epochs 15"}))
    assert record_command(old, "fsg train --resume", resume=True) == "fsg train --epochs 15 && fsg train --resume"
    assert (old / "commands.txt").read_text().splitlines() == ["fsg train --epochs 15", "fsg train --resume"]


def test_no_bf16_verdict_from_a_session_that_ran_fp32(monkeypatch):
    """On a CPU without native bf16 OpenVINO computes fp32: release records no bf16 parity from it."""
    from pathlib import Path

    from fsg.bench.model_bench import check_bf16
    from fsg.ort_session import openvino_available
    from fsg.train.evaluate import evaluate_model

    from .toydata import toy_samples

    if not openvino_available():
        import pytest

        pytest.skip("the OpenVINO build of onnxruntime is not installed here")
    models = Path(__file__).resolve().parents[2] / "models"
    onnx, card = models / "ggcnn2-depth.onnx", json.loads((models / "ggcnn2-depth.json").read_text())
    samples = toy_samples(2, seed=7)
    ref = {"test": evaluate_model(onnx, samples, card, 1, False)}
    monkeypatch.setattr("fsg.ort_session.cpu_flags", lambda *a: frozenset({"avx2"}))
    assert check_bf16(onnx, card, {"test": samples}, ref, 1) is None
    monkeypatch.setattr("fsg.ort_session.cpu_flags", lambda *a: frozenset({"avx2", "amx_bf16"}))
    rec = check_bf16(onnx, card, {"test": samples}, ref, 1)  # told it has bf16: a record (bf16 or not, here)
    assert rec is not None and rec["precision"] == "bf16" and set(rec["checks"]) == {"test"}
