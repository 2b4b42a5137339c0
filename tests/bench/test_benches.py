"""The benchmarks run end to end on small settings: real service (uvicorn, onnxruntime), real
executor (Zenoh, PyBullet UR5), seeded trials, JSON / Markdown / PNG outputs."""

import json
import shutil

import pytest
from fsg.bench import model_bench
from fsg_tools.bench import grasp_bench, height_bench
from fsg_tools.sim_cell import SimCell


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
    from fsg.sim.objects import object_library
    from fsg_tools.bench.trials import make_trials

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
    (tmp_path / "suite").symlink_to(data)  # an out-of-distribution split, scored under its own name
    before = json.loads((models / "ggcnn2-depth.json").read_text())
    res = model_bench.run(["ggcnn2-depth"], str(models), str(data), threads=1, repeats=2, warmup=1,
                          eval_scenes=2, work_dir=str(tmp_path / "int8"), update_cards=True,
                          provider="openvino", precision="bf16", ood_dirs=[str(tmp_path / "suite")])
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
    assert set(others[0]["splits"]) == {"test", "suite"}
    rec = after.pop("runtime")
    assert after == before  # only the runtime key changed
    assert set(rec["checks"]) == {"test", "suite"}
    assert rec["bf16_parity"] == all(s["parity"]["ok"] for s in others[0]["splits"].values())
    assert rec["onnx_sha256"] == before["onnx_sha256"]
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
    from fsg_tools.bench import clutter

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
    # each request avoided the grasps that failed since the last success (the cell's memory)
    assert data["avoid_failed"] is True and rnd["log"][0]["avoided"] == 0
    for prev, nxt in zip(rnd["log"], rnd["log"][1:]):
        assert nxt["avoided"] == (0 if prev["success"] else prev["avoided"] + (prev["reason"] != "no grasp"))
    assert data["clearance_rate"] == rnd["in_basket"] / 3
    assert json.loads((tmp_path / "c.json").read_text())["methods"]["FSG"]["attempts"] == rnd["attempts"]
    assert (tmp_path / "clutter_bench.png").stat().st_size > 1000 and (tmp_path / "clutter_bench.md").exists()


def test_clutter_rounds_repeat_for_a_seed():
    from fsg_tools.bench.clutter import make_rounds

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


def test_grasp_bench_on_the_stereo_sensor(random_models, tmp_path):
    """`--sensor stereo`: one stereo cell renders for every method; a result per method, sensor recorded;
    the report names world and sensor and refuses to merge a run of another sensor."""
    made = []

    def factory(sensor):
        made.append(sensor)
        return SimCell(sensor=sensor, seed=0, models_dir=str(random_models))

    data = grasp_bench.run(["fsg", "ggcnn2-rgbd"], trials_per_object=1, seed=4, objects=["box"],
                           out_dir=str(tmp_path), json_path=str(tmp_path / "s.json"), cell_factory=factory,
                           sensor="stereo")
    assert made == ["stereo"] and (data["world"], data["sensor"]) == ("fixed", "stereo")
    assert set(data["methods"]) == {"FSG", "RGBD-based GG-CNN2"} == set(data["method_sensors"])
    for recs in data["records"].values():
        (r,) = recs
        assert r["sensor"] == "stereo" and r["world"] == "fixed" and "draw" not in r
        assert r["inference_ms"] > 0 and ("final_state" in r or r["reason"]) and len(r["model_sha256"]) == 64
    assert "## Table I (simulation, fixed world, stereo sensor)" in (tmp_path / "grasp_bench.md").read_text()
    other = json.loads((tmp_path / "s.json").read_text())
    other["sensor"] = "fuzzy"
    (tmp_path / "f.json").write_text(json.dumps(other))
    with pytest.raises(ValueError, match="world, sensor"):
        grasp_bench.merge([str(tmp_path / "s.json"), str(tmp_path / "f.json")], str(tmp_path / "m"))
    grasp_bench.merge([str(tmp_path / "s.json")], str(tmp_path / "m"))
    assert "fixed world, stereo sensor" in (tmp_path / "m" / "grasp_bench.md").read_text()


def test_only_an_ideal_sensor_method_keeps_its_sensor():
    from fsg_tools.bench.grasp_bench import ABLATIONS, METHODS, on_sensor

    assert on_sensor(METHODS["fsg"], "stereo").sensor == "stereo"
    assert on_sensor(ABLATIONS["fsg-ideal-sensor"], "stereo") == ABLATIONS["fsg-ideal-sensor"]
    assert on_sensor(METHODS["ggcnn2-depth"], None) == METHODS["ggcnn2-depth"]
    with pytest.raises(ValueError, match="sensor must be one of"):
        on_sensor(METHODS["fsg"], "lidar")


def test_grasp_bench_random_world_same_draw_for_every_method(cell, tmp_path):
    """`--world random`: each trial's draw comes from its seed, is recorded, and is the same for every
    method; the world is back at the layout afterwards."""
    from fsg.sim.layout import default_camera
    from fsg.sim.objects import object_library
    from fsg_tools.bench.trials import make_trials

    data = grasp_bench.run(["fsg", "ggcnn2-depth"], trials_per_object=1, seed=2, objects=["box"],
                           out_dir=str(tmp_path), json_path=str(tmp_path / "r.json"),
                           cell_factory=lambda sensor: _Borrowed(cell), world="random")
    (t,) = make_trials(object_library("test"), 1, 2, ["box"])
    (a,), (b,) = data["records"]["FSG"], data["records"]["Depth-based GG-CNN2"]
    assert a["draw"] == b["draw"] == grasp_bench.world_draw(t.seed, "mix").to_dict()
    assert a["sensor"] == b["sensor"] == a["draw"]["sensor"] and a["world"] == "random"
    assert (data["world"], data["sensor"]) == ("random", "mix")
    from fsg.sim.randomise import WorldDraw

    stored = json.loads((tmp_path / "r.json").read_text())["records"]["FSG"][0]["draw"]
    assert WorldDraw.from_dict(stored) == grasp_bench.world_draw(t.seed, "mix")  # the JSON rebuilds the world
    with cell.scene() as w:
        assert w.camera.T_world_camera == pytest.approx(default_camera().T_world_camera) and w.sensor == "fuzzy"


def test_random_world_frame_renders_the_true_camera_and_sends_the_recorded_one(cell):
    """The frame comes from the drawn (true) camera; the service gets the drawn intrinsics with the
    recorded extrinsic and table plane (the draw's calibration error); an ideal-sensor method gets true
    depth in the same world; the layout is restored."""
    import numpy as np
    from fsg.sim.randomise import camera_pose, recorded_extrinsic, recorded_plane
    from fsg_tools.sim_cell import capture_known

    draw = grasp_bench.world_draw((0, 1, 2), "stereo")
    T_true = camera_pose(draw.height_m, draw.tilt_deg, draw.tilt_azimuth_deg, draw.roll_deg, draw.aim_xy_m)
    with cell.scene() as w:
        T0, before = w.camera.T_world_camera.copy(), (w.camera.intrinsics, w.sensor, tuple(w.table_rgb), dict(w.light))
        frame, cam, plane = capture_known(w, np.random.default_rng(0), draw)
        ideal, _, _ = capture_known(w, np.random.default_rng(0), draw, sensor="ideal")
        assert (w.camera.intrinsics, w.sensor, tuple(w.table_rgb), dict(w.light)) == before
        assert np.array_equal(w.camera.T_world_camera, T0)
    assert frame.sensor == "stereo" and frame.camera.T_world_camera == pytest.approx(T_true)
    k = draw.camera_intrinsics
    assert cam.intrinsics == k and frame.rgb.shape == (k.height, k.width, 3)
    assert cam.T_world_camera == pytest.approx(recorded_extrinsic(T_true, draw))
    assert np.abs(cam.T_world_camera - T_true).max() > 1e-4  # the calibration error is there
    assert plane.coefficients == pytest.approx(recorded_plane(frame.table_plane, draw).coefficients)
    assert ideal.sensor == "ideal" and np.array_equal(ideal.depth, ideal.depth_ideal)


def test_clutter_round_in_the_random_world_keeps_its_draw(cell, tmp_path):
    from fsg_tools.bench import clutter

    data = clutter.run(["fsg"], objects=2, rounds=1, seed=3, max_failures=1, out_dir=str(tmp_path),
                       json_path=str(tmp_path / "c.json"), cell_factory=lambda sensor: _Borrowed(cell),
                       world="random", sensor="fuzzy")
    (rnd,) = data["methods"]["FSG"]["by_round"]
    (_, drop_seed), = clutter.make_rounds(24, 2, 1, 3)
    assert rnd["draw"] == grasp_bench.world_draw(drop_seed, "fuzzy").to_dict() and rnd["sensor"] == "fuzzy"
    assert (data["world"], data["sensor"]) == ("random", "fuzzy")
    assert "random world, fuzzy sensor" in (tmp_path / "clutter_bench.md").read_text()


def test_grasp_bench_cli_rejects_an_unknown_world_or_sensor(tmp_path, capsys):
    from fsg.cli import main

    for args, msg in ((["--world", "moon"], "argument --world: invalid choice: 'moon' (choose from 'fixed', 'random')"),
                      (["--sensor", "lidar"], "argument --sensor: invalid choice: 'lidar'")):
        with pytest.raises(SystemExit) as exc:
            main(["bench", "grasp", *args, "--out", str(tmp_path)])
        assert exc.value.code == 2 and msg in capsys.readouterr().err
    assert main(["bench", "grasp", "--sensor", "mix", "--out", str(tmp_path)]) == 2
    assert "--world / --sensor: sensor 'mix' (drawn per trial) needs world 'random'" in capsys.readouterr().err
    assert not list(tmp_path.iterdir())
