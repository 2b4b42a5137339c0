"""`scene_draw_labels`: each scene's recorded draw field, the layout's value where none was drawn,
and `fsg eval --by / --part` on a generated set."""

import json

import pytest

pytest.importorskip("pybullet")

from fsg.sim.dataset import generate  # noqa: E402
from fsg.sim.dataset_reader import load_dataset, scene_draw_labels  # noqa: E402


@pytest.fixture(scope="module")
def mixed(tmp_path_factory):
    out = tmp_path_factory.mktemp("mix") / "d"
    generate(out, scenes=5, split="test", seed=5, sensor="mix", world="random", progress=False)
    return out


def test_labels_are_the_recorded_draw_of_every_scene(mixed):
    ds = load_dataset(mixed)
    for field in ("sensor", "camera", "table"):
        labels = scene_draw_labels(mixed, field)
        assert labels == {f"test{i}": str(ds[i]["draw"][field]) for i in range(len(ds))}
    assert set(scene_draw_labels(mixed, "sensor").values()) <= {"fuzzy", "stereo"}
    assert scene_draw_labels(mixed, "tilt") == {f"test{i}": "straight" if ds[i]["draw"]["tilt_deg"] == 0 else "tilted"
                                                for i in range(len(ds))}
    with pytest.raises(ValueError, match="draw field must be one of"):
        scene_draw_labels(mixed, "light")


def test_a_scene_of_the_layout_world_has_the_layout_values(tmp_path):
    generate(tmp_path / "fixed", scenes=2, split="test", seed=1, sensor="ideal", progress=False)
    assert load_dataset(tmp_path / "fixed")[0]["draw"] is None  # nothing drawn: the layout's world
    assert scene_draw_labels(tmp_path / "fixed", "sensor") == {"test0": "ideal", "test1": "ideal"}
    assert set(scene_draw_labels(tmp_path / "fixed", "table").values()) == {"wood"}
    assert set(scene_draw_labels(tmp_path / "fixed", "table_pattern").values()) == {"none"}
    assert set(scene_draw_labels(tmp_path / "fixed", "tilt").values()) == {"straight"}
    generate(tmp_path / "tilted", scenes=1, split="test", seed=1, overrides={"tilt_deg": 10.0}, progress=False)
    assert scene_draw_labels(tmp_path / "tilted", "tilt") == {"test0": "tilted"}


def test_the_eval_command_offers_every_draw_field():
    import argparse

    from fsg.sim.dataset_reader import DRAW_LABEL_FIELDS
    from fsg.train.cli import register

    sub = argparse.ArgumentParser().add_subparsers()
    register(sub)
    by = next(a for a in sub.choices["eval"]._actions if a.dest == "by")
    assert tuple(by.choices) == DRAW_LABEL_FIELDS


def test_eval_scores_each_sensor_and_the_runs_validation_part(mixed, tmp_path):
    from pathlib import Path

    from fsg.cli import main
    from fsg.train.samples import split_indices

    model = str(Path(__file__).resolve().parents[2] / "models" / "fsg.onnx")
    js = tmp_path / "m.json"
    assert main(["eval", "--model", model, "--data", str(mixed), "--by", "sensor", "--json", str(js),
                 "--threads", "1"]) == 0
    m = json.loads(js.read_text())
    sensors = scene_draw_labels(mixed, "sensor")
    groups = m["by"]["groups"]
    assert m["by"]["field"] == "sensor" and set(groups) == set(sensors.values())
    assert sum(g["scenes"] for g in groups.values()) == m["scenes"]
    for value, g in groups.items():
        assert g["scenes"] == sum(v == value for v in sensors.values())
    # --part val: the card's run split (validation fraction 0.1 of 5 scenes -> 1 scene)
    assert main(["eval", "--model", model, "--data", str(mixed), "--part", "val", "--json", str(js),
                 "--threads", "1"]) == 0
    _, va = split_indices(5, 0.1, 0)
    assert json.loads(js.read_text())["scenes"] == len(va) == 1
    assert main(["eval", "--model", model, "--data", str(mixed), "--part", "val", "--limit", "3"]) == 2


def test_by_needs_a_generated_dataset(tmp_path, capsys):
    from pathlib import Path

    from fsg.cli import main

    (tmp_path / "cornell").mkdir()
    model = str(Path(__file__).resolve().parents[2] / "models" / "fsg.onnx")
    assert main(["eval", "--model", model, "--data", str(tmp_path / "cornell"), "--by", "sensor"]) == 2
    assert "--by sensor" in capsys.readouterr().err
