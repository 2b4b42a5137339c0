"""The benchmarks run end to end on small settings: real service (uvicorn, onnxruntime), real
executor (Zenoh, PyBullet UR5), seeded trials, JSON / Markdown / PNG outputs."""

import json
import shutil

import pytest
from fsg.bench import grasp_bench, height_bench, model_bench
from fsg.bench.cell import SimCell


@pytest.fixture(scope="module")
def cell(random_models):
    c = SimCell(sensor="fuzzy", seed=0, models_dir=str(random_models), executor=True)
    yield c
    c.close()


def test_grasp_bench_runs_trials_through_service_and_executor(cell, tmp_path):
    out = grasp_bench.run(["fsg", "ggcnn2-depth"], trials_per_object=1, seed=3, objects=["box", "coin"],
                          out_dir=str(tmp_path), json_path=str(tmp_path / "g.json"),
                          cell_factory=lambda sensor: _Borrowed(cell))
    data = json.loads((tmp_path / "g.json").read_text())
    from fsg.sim.objects import object_library

    n = sum(1 for s in object_library("test") if s.family in ("box", "coin"))  # one trial per object
    assert data["trials"] == n and 0.0 <= data["success_rate"] <= 1.0
    assert set(data["methods"]) == {"FSG", "Depth-based GG-CNN2"}
    recs = data["records"]["FSG"]
    assert [r["object"] for r in recs] == [r["object"] for r in data["records"]["Depth-based GG-CNN2"]]
    for r in recs:  # every trial went through the service and ended in a final state or a reason
        assert r["inference_ms"] > 0 and ("final_state" in r or r["reason"])
    assert (tmp_path / "grasp_bench.md").read_text().count("|") > 10
    assert (tmp_path / "grasp_bench.png").stat().st_size > 1000
    assert out["by_category"]


def test_height_bench_per_object(cell, tmp_path):
    data = height_bench.run(trials_per_object=2, seed=1, objects=["box"], out_dir=str(tmp_path),
                            json_path=str(tmp_path / "h.json"), cell=cell)
    (row,) = data["objects"].values()
    assert row["trials"] == 2 and row["abs_error_mm"] >= 0 and row["true_height_mm"] >= 0
    assert json.loads((tmp_path / "h.json").read_text())["mean_abs_error_mm"] == pytest.approx(row["abs_error_mm"])


def test_trials_repeat_for_a_seed(cell):
    """Same seed, same scene: the dropped object lands at the same pose."""
    from fsg.bench.trials import make_trials
    from fsg.sim.objects import object_library

    specs = object_library("test")
    t = make_trials(specs, 1, seed=9, objects=["box"])[0]
    poses = []
    for _ in range(2):
        with cell.scene() as world:
            world.remove_all()
            (b,) = world.spawn([specs[t.object_index]], t.rng())
            poses.append(world.object_pose(b)[0])
    assert poses[0] == pytest.approx(poses[1], abs=1e-6)


def test_model_bench_times_every_runtime(random_models, tmp_path):
    res = model_bench.run(["ggcnn2-depth"], str(random_models), None, threads=1, repeats=2, warmup=1,
                          json_path=str(tmp_path / "m.json"), work_dir=str(tmp_path / "int8"))
    row = res["rows"][0]
    for v in model_bench.VARIANTS:
        assert row[v]["median_ms"] > 0
    assert row["int8_accuracy"]["checked"] is False  # no data given: stated, not invented
    assert (tmp_path / "int8" / "ggcnn2-depth.int8.onnx").exists()
    assert [(r["provider"], r["precision"]) for r in row["runtimes"]] == list(model_bench.RUNTIMES)
    assert all(r["latency"]["p95_ms"] >= r["latency"]["median_ms"] > 0 for r in row["runtimes"])
    assert row["runtimes"][0]["ran"] == "cpu fp32" and row["ort-fp32"] == row["runtimes"][0]["latency"]
    assert row["runtime_record"] is None  # nothing scored: no verdict for the card


def test_model_bench_parity_on_test_scenes_and_the_card_record(random_models, tmp_path):
    """Accuracy per provider / precision on real (generated) test scenes, parity against CPU fp32, and the
    verdict written into the card's runtime key only."""
    pytest.importorskip("pybullet")
    from fsg.cli import main
    from fsg.ort_session import card_bf16_parity

    data, models = tmp_path / "test", tmp_path / "models"
    shutil.copytree(random_models, models)
    assert main(["data", "generate", "--out", str(data), "--split", "test", "--scenes", "3", "--seed", "2"]) == 0
    before = json.loads((models / "ggcnn2-depth.json").read_text())
    res = model_bench.run(["ggcnn2-depth"], str(models), str(data), threads=1, repeats=2, warmup=1,
                          eval_scenes=2, work_dir=str(tmp_path / "int8"), update_cards=True,
                          provider="openvino", precision="bf16")
    (row,) = res["rows"]
    ref, *others = row["runtimes"]
    assert (ref["provider"], ref["precision"]) == ("cpu", "fp32") and ref["splits"]["test"]["parity"]["ok"]
    assert [(r["provider"], r["precision"]) for r in others] == [("openvino", "bf16")]
    after = json.loads((models / "ggcnn2-depth.json").read_text())
    if others[0]["ran"] != "openvino bf16":  # no OpenVINO here: nothing measured, card unchanged
        assert row["runtime_record"] is None and after == before
        return
    sp = others[0]["splits"]["test"]
    assert sp["scenes"] == ref["splits"]["test"]["scenes"] and 0 <= sp["top1"] <= 1
    rec = after.pop("runtime")
    assert after == before  # only the runtime key changed
    assert rec["bf16_parity"] == sp["parity"]["ok"] and rec["onnx_sha256"] == before["onnx_sha256"]
    assert card_bf16_parity({**before, "runtime": rec}) is rec["bf16_parity"]
    assert res["cards_written"] == [str(models / "ggcnn2-depth.json")]


class _Borrowed:
    """Lend the module's cell to the benchmark without letting it close it."""

    def __init__(self, cell):
        self._cell = cell

    def __getattr__(self, name):
        return getattr(self._cell, name)

    def close(self):
        pass


def test_clutter_rounds_clear_the_table_or_stop(cell, tmp_path):
    """Clutter mode: N objects at once, attempts until the table is clear / K failures in a row."""
    from fsg.bench import clutter

    data = clutter.run(["fsg"], objects=3, rounds=1, seed=2, max_failures=2, out_dir=str(tmp_path),
                       json_path=str(tmp_path / "c.json"), cell_factory=lambda sensor: _Borrowed(cell))
    (rnd,) = data["methods"]["FSG"]["by_round"]
    assert rnd["objects"] == 3 and len(set(rnd["shape_ids"])) == 3
    assert 1 <= rnd["attempts"] <= 2 * 3 + 2 and len(rnd["log"]) == rnd["attempts"]
    if rnd["stop"] == "2 failures in a row":
        assert [a["success"] for a in rnd["log"][-2:]] == [False, False]
    else:
        assert rnd["stop"] in ("table clear", "attempt limit")
    assert rnd["picked"] == sum(a["success"] for a in rnd["log"]) and rnd["in_basket"] >= rnd["picked"]
    assert data["clearance_rate"] == rnd["in_basket"] / 3
    assert json.loads((tmp_path / "c.json").read_text())["methods"]["FSG"]["attempts"] == rnd["attempts"]
    assert (tmp_path / "clutter_bench.png").stat().st_size > 1000 and (tmp_path / "clutter_bench.md").exists()


def test_clutter_rounds_repeat_for_a_seed():
    from fsg.bench.clutter import make_rounds

    assert make_rounds(24, 5, 3, seed=1) == make_rounds(24, 5, 3, seed=1)
    assert make_rounds(24, 5, 3, seed=1) != make_rounds(24, 5, 3, seed=2)
    assert all(len(set(idx)) == 5 for idx, _ in make_rounds(24, 5, 3, seed=1))
    with pytest.raises(ValueError, match="1..24"):
        make_rounds(24, 30, 1, seed=0)


def test_grasp_bench_outcomes_repeat_for_a_seed(random_models, tmp_path):
    """Same seed, same code, fresh cells: the same grasps and the same outcomes, trial by trial."""
    runs = []
    for k in range(2):
        data = grasp_bench.run(["fsg"], trials_per_object=1, seed=5, objects=["box", "coin"],
                               out_dir=str(tmp_path / str(k)), json_path=str(tmp_path / f"{k}.json"),
                               cell_factory=lambda sensor: SimCell(sensor=sensor, seed=5,
                                                                   models_dir=str(random_models)))
        runs.append([(r["object"], r["success"], r.get("pixel"), r["reason"]) for r in data["records"]["FSG"]])
    assert runs[0] == runs[1] and len(runs[0]) >= 2


def _user_objects_file():
    from pathlib import Path

    return Path(__file__).parents[1] / "sim" / "user_objects_example" / "objects.yaml"


def test_grasp_bench_on_user_objects_only(cell, tmp_path):
    """`fsg bench grasp --objects-file FILE --trials N`: the protocol on the file's objects only."""
    from fsg.sim.user_objects import load_objects_file

    data = grasp_bench.run(["fsg"], trials_per_object=2, seed=1, objects=["steel_can"], out_dir=str(tmp_path),
                           json_path=str(tmp_path / "u.json"), cell_factory=lambda sensor: _Borrowed(cell),
                           specs=load_objects_file(_user_objects_file()))
    recs = data["records"]["FSG"]
    assert [r["object"] for r in recs] == ["user/steel_can"] * 2 and data["objects"] == 1
    assert all(r["categories"] == ["specular"] and r["inference_ms"] > 0 for r in recs)


def test_grasp_bench_cli_rejects_a_bad_objects_file_before_starting(tmp_path, capsys):
    from fsg.cli import main

    bad = tmp_path / "o.json"
    bad.write_text('[{"name": "cup", "mesh": "cup.obj", "material": "plastic", "scale": -2}]')
    assert main(["bench", "grasp", "--objects-file", str(bad), "--out", str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert "objects[0] 'cup': scale: a positive number or [sx, sy, sz] expected, got -2" in err
    assert "objects[0] 'cup': name: 'cup' is a built-in object family" in err
    assert main(["bench", "grasp", "--objects-file", str(_user_objects_file()), "--clutter", "3"]) == 2
    assert not list(tmp_path.glob("grasp_bench*"))
