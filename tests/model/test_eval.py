"""Evaluation: a hand-built case with a known accuracy, and the ONNX path end to end."""

import math

import numpy as np
import pytest
from fsg.geometry import GraspRectangle
from fsg.train.datasets import GraspSample
from fsg.train.evaluate import evaluate_model, evaluate_scene, format_table, summarise
from fsg.train.labels import paint_labels

from .toydata import toy_samples

CARD = {"input": {"channels": ["depth", "r", "g", "b"]}, "output": {"width_scale_px": 150.0, "height_scale_m": 0.2},
        "postprocess": {"gaussian_sigma_px": 2.0}}


def outputs_for(rect, height_m):
    maps = paint_labels([rect], heights_m=[height_m])
    return {k: v[None, None] for k, v in maps.items()}


def sample_for(rect, height_m, cat):
    return GraspSample(None, np.ones((300, 300), np.float32), [rect], [height_m], [(cat,)], [0], None, cat)


def test_hand_built_case_gives_known_accuracy_and_height_error():
    gt = [GraspRectangle.from_grasp(150, 150, 0.3, 60, 30), GraspRectangle.from_grasp(100, 200, -1.0, 40, 20),
          GraspRectangle.from_grasp(200, 100, 1.2, 50, 25), GraspRectangle.from_grasp(120, 120, 0.0, 60, 30)]
    preds = [gt[0],                                                  # exact: success, h err 10 mm
             GraspRectangle.from_grasp(100, 200, -1.0 + math.radians(20), 40, 20),  # 20 deg off: success
             GraspRectangle.from_grasp(200, 100, 1.2 + math.radians(45), 50, 25),   # 45 deg off: failure
             GraspRectangle.from_grasp(190, 120, 0.0, 60, 30)]                      # 70 px away: failure
    results = []
    for i, (g, p) in enumerate(zip(gt, preds)):
        cat = "flat" if i % 2 else "transparent"
        results.append(evaluate_scene(outputs_for(p, 0.05), sample_for(g, 0.04, cat), CARD))
    m = summarise(results)
    assert m["grasp_accuracy"] == pytest.approx(0.5)
    assert m["grasp_accuracy_top5"] == pytest.approx(0.5)
    assert m["height_mae_mm"] == pytest.approx(10.0, abs=0.05)
    assert m["per_class"]["transparent"]["grasp_accuracy"] == pytest.approx(0.5)  # scenes 0 (ok), 2 (fail)
    assert m["per_class"]["flat"]["grasp_accuracy"] == pytest.approx(0.5)
    assert m["height_bias_mm"] == pytest.approx(10.0, abs=0.05)  # every h is 10 mm above its label
    assert "height_slope" not in m  # one label height: no fit
    assert "transparent" in format_table("x", m)


def test_the_height_fit_shows_a_head_that_shrinks_heights_towards_a_mean():
    gt = GraspRectangle.from_grasp(150, 150, 0.3, 60, 30)
    results = [evaluate_scene(outputs_for(gt, 0.5 * h + 0.02), sample_for(gt, h, "opaque"), CARD)
               for h in (0.01, 0.04, 0.08, 0.12)]
    m = summarise(results)
    assert m["height_slope"] == pytest.approx(0.5, abs=0.01)
    assert m["height_intercept_mm"] == pytest.approx(20.0, abs=0.3)
    assert m["height_bias_mm"] == pytest.approx(np.mean([0.02 - 0.5 * h for h in (0.01, 0.04, 0.08, 0.12)]) * 1000,
                                                 abs=0.3)
    assert m["per_class"]["opaque"]["height_slope"] == pytest.approx(0.5, abs=0.01)


def test_top5_counts_a_lower_ranked_match():
    gt = GraspRectangle.from_grasp(150, 150, 0.0, 60, 30)
    wrong = paint_labels([GraspRectangle.from_grasp(60, 60, 1.0, 60, 30)])
    right = paint_labels([gt])
    outs = {k: (wrong[k] + 0.6 * right[k])[None, None] for k in ("quality", "cos2", "sin2", "width")}
    r = evaluate_scene(outs, sample_for(gt, 0.0, "opaque"), CARD)
    assert not r.top1 and r.top5


def test_evaluate_model_runs_onnx_on_toy_scenes(tmp_path):
    from fsg.model.export import export_random_model

    path = export_random_model("ggcnn2-depth", tmp_path / "ggcnn2-depth.onnx", seed=0)
    samples = toy_samples(3, seed=4)
    m = evaluate_model(path, samples, threads=1, progress=False)
    assert m["scenes"] == 3 and 0.0 <= m["grasp_accuracy"] <= 1.0
    assert m["inference_ms"] > 0
    # no height head: height error comes from the measured depth (finite on a flat table)
    assert m["height_mae_mm"] is not None


def test_ood_suite_command_generates_scores_and_writes_cards(tmp_path):
    """`fsg eval --suite` on two suites of 3 scenes: generated once, scored for two models in one
    run, a table row per model and suite, the figures in JSON and in each card."""
    import json
    import shutil
    import subprocess
    import sys
    from pathlib import Path

    repo = Path(__file__).resolve().parents[2]
    models = tmp_path / "models"
    models.mkdir()
    for name in ("fsg", "ggcnn2-depth"):
        for ext in (".onnx", ".json"):
            shutil.copy(repo / "models" / f"{name}{ext}", models / f"{name}{ext}")
    cmd = [sys.executable, "-m", "fsg.cli", "eval", "--suite", "parametric,camera_0.6m", "--scenes", "3",
           "--suite-dir", str(tmp_path / "ood"), "--json", str(tmp_path / "ood.json"), "--write-cards",
           "--threads", "1", "--model", str(models / "fsg.onnx"), str(models / "ggcnn2-depth.onnx")]
    r = subprocess.run(cmd, capture_output=True, text=True, timeout=240)
    assert r.returncode == 0, r.stderr[-2000:]
    rows = [ln for ln in r.stdout.splitlines() if ln.startswith("| fsg") or ln.startswith("| ggcnn2-depth")]
    assert len(rows) == 4 and any("camera_0.6m" in ln for ln in rows)
    res = json.loads((tmp_path / "ood.json").read_text())
    assert set(res) == {"fsg", "ggcnn2-depth"} and set(res["fsg"]) == {"parametric", "camera_0.6m"}
    assert res["fsg"]["camera_0.6m"]["scenes"] >= 1
    man = json.loads((tmp_path / "ood" / "camera_0.6m-3" / "manifest.json").read_text())
    assert man["overrides"] == {"height_m": 0.6} and man["complete"]
    card = json.loads((models / "fsg.json").read_text())
    assert card["metrics_ood"]["camera_0.6m"] == res["fsg"]["camera_0.6m"]
    bad = subprocess.run(cmd[:5] + ["nope"] + cmd[6:], capture_output=True, text=True, timeout=60)
    assert bad.returncode == 2 and "unknown suite" in bad.stderr


def test_height_plot_draws_the_pairs_per_class_and_refuses_scenes_without_heights(tmp_path):
    import cv2
    from fsg.train.height_plot import height_pairs, plot_height_fit

    gt = GraspRectangle.from_grasp(150, 150, 0.3, 60, 30)
    hs, cats = (0.01, 0.04, 0.08, 0.12), ("opaque", "flat", "opaque", "transparent")
    results = [evaluate_scene(outputs_for(gt, 0.5 * h + 0.02), sample_for(gt, h, c), CARD) for h, c in zip(hs, cats)]
    pairs = height_pairs(results)
    assert sorted(pairs) == ["all", "flat", "opaque", "transparent"]
    assert pairs["all"].shape == (4, 2) and pairs["opaque"].shape == (2, 2)
    np.testing.assert_allclose(pairs["opaque"][:, 0], [0.01, 0.08])
    np.testing.assert_allclose(pairs["opaque"][:, 1], [0.025, 0.06], atol=5e-4)  # the head's h* = 0.5 h + 20 mm
    img = cv2.imread(str(plot_height_fit(results, tmp_path / "h.png", "shrinking head")))
    assert img is not None and img.shape[0] > 300 and img.shape[1] > 800  # 2 rows x 3 panels
    no_height = [evaluate_scene(outputs_for(gt, 0.05), GraspSample(None, np.ones((300, 300), np.float32), [gt], None,
                                                                   [("flat",)], [0], None, "flat"), CARD)]
    with pytest.raises(ValueError, match="no scene has both"):
        plot_height_fit(no_height, tmp_path / "none.png", "x")
    assert not (tmp_path / "none.png").exists()


def test_eval_cli_writes_the_height_plot_beside_its_json(tmp_path):
    """fsg eval --height-plot on the shipped FSG and 2 generated scenes: the metrics and the picture;
    with --suite it is refused before anything runs."""
    import json
    from pathlib import Path

    pytest.importorskip("pybullet")
    from fsg.cli import main
    from fsg.sim.dataset import generate

    generate(tmp_path / "d", scenes=2, split="test", seed=3, progress=False)
    model = str(Path(__file__).resolve().parents[2] / "models" / "fsg.onnx")
    rc = main(["eval", "--model", model, "--data", str(tmp_path / "d"), "--json", str(tmp_path / "m.json"),
               "--height-plot", str(tmp_path / "h.png"), "--threads", "1"])
    assert rc == 0 and json.loads((tmp_path / "m.json").read_text())["scenes"] == 2
    assert (tmp_path / "h.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert main(["eval", "--model", model, "--suite", "ood", "--height-plot", str(tmp_path / "s.png")]) == 2
    assert not (tmp_path / "s.png").exists()


def test_no_height_fit_over_labels_that_barely_spread():
    """Flat objects' labels span a few millimetres: a slope over them is noise, so none is given."""
    gt = GraspRectangle.from_grasp(150, 150, 0.3, 60, 30)
    results = [evaluate_scene(outputs_for(gt, 0.03 - h), sample_for(gt, h, "flat"), CARD) for h in (0.001, 0.003, 0.005)]
    m = summarise(results)
    assert "height_slope" not in m and m["height_bias_mm"] == pytest.approx(30 - 2 * 3, abs=0.3)


def test_a_wider_opening_than_the_labels_teach_is_scored_at_the_taught_opening():
    """The service's opening limit (fsg.postprocess.limit_openings) holds in fsg eval too: a 150 px
    answer over a 60 px label fails the IoU unlimited and matches once capped at 95 mm (68 px on
    this 1.4 mm/px view's table, a little more at the 40 mm top)."""
    from fsg.geometry import CameraIntrinsics

    metric = {**CARD, "input": {**CARD["input"], "ground_resolution_m": 0.0014}}
    gt = GraspRectangle.from_grasp(150, 150, 0.3, 60, 30)
    view_k = CameraIntrinsics(1 / 0.0014, 1 / 0.0014, 149.5, 149.5, 300, 300)
    sample = GraspSample(None, np.ones((300, 300), np.float32), [gt], [0.04], [("opaque",)], [0], None, "cup",
                         view_k)
    outs = outputs_for(GraspRectangle.from_grasp(150, 150, 0.3, 150, 75), 0.04)
    assert evaluate_scene(outs, sample, metric).top1
    off = {**metric, "postprocess": {**CARD["postprocess"], "max_opening_m": None}}
    assert not evaluate_scene(outs, sample, off).top1
    assert not evaluate_scene(outs, sample, CARD).top1  # a plain crop (no resolution): no limit


def test_summarise_by_scores_each_group_apart():
    """Two groups with known accuracies, and a scene whose label is missing counts under "?"."""
    from fsg.train.evaluate import summarise_by

    gt = GraspRectangle.from_grasp(150, 150, 0.3, 60, 30)
    far = GraspRectangle.from_grasp(60, 60, 0.3, 60, 30)
    results = []
    for i, pred in enumerate([gt, gt, far, gt, far]):
        s = sample_for(gt, 0.04, "transparent")
        s.scene_id = f"test{i}"
        results.append(evaluate_scene(outputs_for(pred, 0.04), s, CARD))
    groups = summarise_by(results, {"test0": "stereo", "test1": "fuzzy", "test2": "stereo", "test3": "fuzzy"})
    assert sorted(groups) == ["?", "fuzzy", "stereo"]
    assert groups["fuzzy"]["grasp_accuracy"] == pytest.approx(1.0) and groups["fuzzy"]["scenes"] == 2
    assert groups["stereo"]["grasp_accuracy"] == pytest.approx(0.5)
    assert groups["?"]["scenes"] == 1 and groups["?"]["grasp_accuracy"] == pytest.approx(0.0)
    assert groups["stereo"]["per_class"]["transparent"]["scenes"] == 2


def test_the_training_split_comes_from_the_card_of_a_run_or_of_a_composite():
    import json
    from pathlib import Path

    from fsg.train.evaluate import card_training_split
    from fsg.train.samples import split_indices
    from fsg.train.trainer import split_indices as trainer_split

    repo = Path(__file__).resolve().parents[2]
    composite = json.loads((repo / "models" / "fsg.json").read_text())
    assert "composition" in composite["training"]
    split = card_training_split(composite)  # the grasp network's run
    hp = composite["training"]["composition"]["grasp"]["training"]["hyperparameters"]
    assert split == {"train_dir": "data/train6", "val_fraction": hp["val_fraction"], "seed": hp["seed"]}
    plain = json.loads((repo / "models" / "ggcnn2-rgbd.json").read_text())
    assert card_training_split(plain)["val_fraction"] == plain["training"]["hyperparameters"]["val_fraction"]
    with pytest.raises(ValueError, match="records no training run"):
        card_training_split({"input": {}, "training": {}})
    # the trainer holds out exactly the scenes `fsg eval --part val` scores
    tr, va = split_indices(1800, 0.1, 0)
    assert len(va) == 180 and len(tr) == 1620 and not set(tr) & set(va)
    np.testing.assert_array_equal(trainer_split(1800, 0.1, 0)[1], va)
