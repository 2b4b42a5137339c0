"""The benchmarks run end to end on small settings: real service (uvicorn, onnxruntime), real
executor (Zenoh, PyBullet UR5), seeded trials, JSON / Markdown / PNG outputs."""

import json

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
