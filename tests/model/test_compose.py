"""fsg compose (fsg.train.compose): one ONNX graph whose grasp maps are one network's and whose
height maps are another's, each as on its own input normalisation, run by the real onnxruntime
and scored by fsg eval's own path; each pair it cannot compose is refused with its field."""

import json
import shutil
from pathlib import Path

import numpy as np
import pytest
from fsg.cli import main
from fsg.ort_session import make_session
from fsg.preprocess import normalise_input
from fsg.train.compose import ComposeError, compose, composite_parity
from fsg.train.evaluate import evaluate_model, load_card

from .test_release import _write_cornell
from .toydata import toy_samples

MODELS = Path(__file__).resolve().parents[2] / "models"
SOURCES: dict[str, Path] = {}


@pytest.fixture(scope="module", autouse=True)
def one_trunk_sources(tmp_path_factory):
    """The networks composed here: a one-trunk FSG (random weights of the real architecture, exported at
    test time; the shipped fsg.onnx is itself a composite) and the shipped RGB-D baseline."""
    from fsg.digest import sha256_file
    from fsg.model.export import export_random_model
    from fsg.train.cards import base_card, write_card

    d = tmp_path_factory.mktemp("sources")
    export_random_model("fsg", d / "fsg.onnx", seed=3)
    card = base_card("fsg", "random-test")
    card["onnx_sha256"] = sha256_file(d / "fsg.onnx")
    write_card(card, d / "fsg.json")
    SOURCES.update(fsg=d, **{"ggcnn2-rgbd": MODELS})
    return d


def _copy(tmp_path, name, rgb_norm=None, dst=None):
    """A one-trunk model under tmp_path, its card's colour normalisation optionally changed (the graph
    is the same, so it is a second network with other input semantics)."""
    dst = tmp_path / (dst or name)
    shutil.copy(SOURCES[name] / f"{name}.onnx", dst.with_suffix(".onnx"))
    card = json.loads((SOURCES[name] / f"{name}.json").read_text())
    if rgb_norm:
        card["input"]["normalisation"]["rgb"] = rgb_norm
    dst.with_suffix(".json").write_text(json.dumps(card))
    return dst.with_suffix(".onnx")


@pytest.fixture(scope="module")
def pair(tmp_path_factory, one_trunk_sources):
    tmp = tmp_path_factory.mktemp("compose")
    grasp = _copy(tmp, "fsg", "standardise", dst="grasp")
    height = _copy(tmp, "fsg", dst="height")
    out = tmp / "composite.onnx"
    card = compose(grasp, height, out, command="fsg compose ...")
    return grasp, height, out, card


def _run(path, rgb, depth):
    sess, _, _ = make_session(path, "cpu", "fp32", 1)
    card = load_card(path)
    x = normalise_input(rgb, depth, card["input"])[None]
    return dict(zip([o.name for o in sess.get_outputs()], sess.run(None, {"input": x})))


def test_grasp_maps_come_from_the_standardised_source_and_heights_from_the_other(pair):
    grasp, height, out, card = pair
    samples = toy_samples(3, seed=4)
    inputs = [(s.rgb, s.depth) for s in samples]
    assert composite_parity(out, grasp, height, inputs) < 1e-3
    # the standardisation is really computed in the graph: the grasp source on the composite's own
    # (mean-normalised) input answers other quality maps than the composite does
    s = samples[0]
    comp, plain = _run(out, s.rgb, s.depth), _run(height, s.rgb, s.depth)
    assert np.abs(comp["quality"] - plain["quality"]).max() > 1e-2
    np.testing.assert_allclose(comp["height"], plain["height"], atol=1e-5)
    # the card: the height source's input contract, both sources recorded
    assert card["input"]["normalisation"]["rgb"] == "scale_1_255_subtract_mean"
    comp_card = card["training"]["composition"]
    assert comp_card["grasp"]["maps"] == ["quality", "cos2", "sin2", "width"]
    assert comp_card["height"]["maps"] == ["height", "height_logvar"]
    assert len(comp_card["grasp"]["onnx_sha256"]) == 64 and card["onnx_sha256"] != comp_card["grasp"]["onnx_sha256"]


def test_the_composite_runs_through_fsg_eval(pair):
    _, _, out, card = pair
    m = evaluate_model(out, toy_samples(4, seed=2), load_card(out), threads=1, progress=False)
    assert m["scenes"] == 4 and 0.0 <= m["grasp_accuracy"] <= 1.0 and m["height_mae_mm"] is not None


def test_pairs_it_cannot_compose_are_refused_with_the_field(tmp_path):
    fsg, rgbd = _copy(tmp_path, "fsg"), _copy(tmp_path, "ggcnn2-rgbd")
    out = tmp_path / "c.onnx"
    with pytest.raises(ComposeError, match="height: ggcnn2-rgbd.onnx has no output height, height_logvar"):
        compose(fsg, rgbd, out)
    with pytest.raises(ComposeError, match="grasp: no ONNX file"):
        compose(tmp_path / "none.onnx", fsg, out)
    std = _copy(tmp_path, "fsg", "standardise", dst="std")
    with pytest.raises(ComposeError, match="grasp input normalisation.rgb 'scale_1_255_subtract_mean' cannot be "
                                           "computed from the height network's 'standardise'"):
        compose(fsg, std, out)
    other = _copy(tmp_path, "fsg", dst="other")
    card = json.loads(other.with_suffix(".json").read_text())
    card["input"]["ground_resolution_m"] = 0.002
    other.with_suffix(".json").write_text(json.dumps(card))
    with pytest.raises(ComposeError, match="input.ground_resolution_m"):
        compose(fsg, other, out)
    other.with_suffix(".json").unlink()
    with pytest.raises(ComposeError, match="height: no model card"):
        compose(fsg, other, out)
    assert not out.exists()


def test_cli_writes_the_model_and_reports_a_bad_pair(tmp_path, capsys):
    grasp, height = _copy(tmp_path, "fsg", "standardise", dst="g"), _copy(tmp_path, "fsg", dst="h")
    out = tmp_path / "m" / "fsg.onnx"
    assert main(["compose", "--grasp", str(grasp), "--height", str(height), "--out", str(out)]) == 0
    assert out.exists() and json.loads(out.with_suffix(".json").read_text())["command"].startswith("fsg compose")
    rgbd = _copy(tmp_path, "ggcnn2-rgbd")
    assert main(["compose", "--grasp", str(grasp), "--height", str(rgbd), "--out", str(tmp_path / "x.onnx")]) == 2
    assert "has no output height" in capsys.readouterr().err


def test_cli_scores_the_composite_on_a_test_split_into_its_card(tmp_path, capsys):
    grasp, height = _copy(tmp_path, "fsg", "standardise", dst="g"), _copy(tmp_path, "fsg", dst="h")
    _write_cornell(tmp_path / "test", 3, 1)
    out = tmp_path / "m" / "fsg.onnx"
    assert main(["compose", "--grasp", str(grasp), "--height", str(height), "--out", str(out),
                 "--test", str(tmp_path / "test"), "--threads", "1"]) == 0
    card = json.loads(out.with_suffix(".json").read_text())
    # the metrics are fsg eval's on that split (the same figures evaluated afresh), as fsg release writes them
    m = card["metrics"]
    assert m["split"] == "test (unseen objects)" and m["scenes"] == 3
    again = evaluate_model(out, load_samples_for(tmp_path / "test", card), card, threads=1, progress=False)
    assert again["grasp_accuracy"] == m["grasp_accuracy"] and again["height_mae_mm"] == m["height_mae_mm"]
    assert "--test" in card["command"] and "model fsg: 3 scenes" in capsys.readouterr().out


def load_samples_for(d, card):
    from fsg.train.datasets import load_samples
    from fsg.view import card_resolution

    return load_samples(d, progress=False, resolution_m=card_resolution(card["input"]))
