"""The height-sigma ablation of `fsg bench grasp`: plans with and without the answer's sigma_m."""

from fsg.cli import main
from fsg_tools.bench import grasp_bench
from fsg_tools.bench.grasp_bench import ABLATIONS, METHODS, MethodCells, plan_from_grasp, without_sigma

TOP = {"quality": 0.9, "world": {"x": 0.01, "y": -0.02, "z": 0.04, "yaw_rad": 0.3, "width_m": 0.05},
       "height": {"predicted_m": 0.05, "measured_m": 0.04, "sigma_m": 0.006}}


def test_plans_carry_sigma_unless_the_method_ignores_it():
    assert plan_from_grasp(TOP, METHODS["fsg"], "cell1", "r1").heights.sigma_m == 0.006
    off = plan_from_grasp(TOP, ABLATIONS["fsg-sigma-off"], "cell1", "r1")
    assert off.heights.sigma_m is None and off.heights.predicted_m == 0.05 and off.use_primitives
    old = {**TOP, "height": {"predicted_m": 0.05, "measured_m": 0.04}}  # an answer without sigma_m
    assert plan_from_grasp(old, METHODS["fsg"], "cell1", None).heights.sigma_m is None


def test_height_sigma_off_applies_to_every_method_on_the_same_cells():
    made = []

    class FakeCell:
        def close(self):
            made.append("closed")

    def factory(sensor):
        made.append(sensor)
        return FakeCell()

    with MethodCells(factory, height_sigma=False) as cells:
        fsg, c1 = cells.get("fsg")
        base, c2 = cells.get("ggcnn2-rgbd")
    assert fsg.label == "FSG (sigma off)" and not fsg.height_sigma and fsg.use_primitives
    assert base.label == METHODS["ggcnn2-rgbd"].label  # no primitives: nothing changes but the flag
    assert c1 is c2 and made == ["fuzzy", "closed"]
    assert without_sigma(ABLATIONS["fsg-sigma-off"]) == ABLATIONS["fsg-sigma-off"]


def test_cli_height_sigma_flag_reaches_the_benchmark(monkeypatch, tmp_path):
    seen = {}

    def fake_run(methods, *args, height_sigma=True, **kw):
        seen.update(methods=methods, height_sigma=height_sigma)
        return {}

    monkeypatch.setattr(grasp_bench, "run", fake_run)
    assert main(["bench", "grasp", "--model", "fsg", "--model", "fsg-sigma-off", "--height-sigma", "off",
                 "--out", str(tmp_path)]) == 0
    assert seen == {"methods": ["fsg", "fsg-sigma-off"], "height_sigma": False}
    assert main(["bench", "grasp", "--model", "fsg", "--out", str(tmp_path)]) == 0
    assert seen["height_sigma"] is True


def test_sigma_k_reaches_the_executor_hand_and_the_json(random_models, tmp_path, monkeypatch):
    """`--sigma-k K`: the benchmark's in-process executor worker runs with that hand (the rest of the
    configured hand kept), and the results' JSON records the hand the trials ran with (read back from
    the worker's own configuration)."""
    import json

    monkeypatch.setenv("FSG_EXECUTOR_HAND__Z1", "-0.003")  # an operator's hand setting survives the flag
    data = grasp_bench.run(["fsg"], trials_per_object=1, seed=3, objects=["coin"], out_dir=str(tmp_path),
                           json_path=str(tmp_path / "k.json"), models_dir=str(random_models), sigma_k=2.0)
    assert data["hand"]["sigma_k"] == 2.0 and data["hand"]["h_c"] == 0.015 and data["hand"]["z1"] == -0.003
    assert json.loads((tmp_path / "k.json").read_text())["hand"]["sigma_k"] == 2.0
    assert data["records"]["FSG"] and all(r["inference_ms"] > 0 for r in data["records"]["FSG"])
    from fsg_tools.sim_cell import SimCell

    cell = SimCell(sensor="fuzzy", seed=0, models_dir=str(random_models), sigma_k=None)
    try:  # without the flag the worker keeps its configured hand (sigma ignored by default)
        assert cell.executor.worker.hand.sigma_k == 0.0 and cell.executor.worker.hand.z1 == -0.003
    finally:
        cell.close()


def test_cli_sigma_k_flag_reaches_the_benchmark_and_a_bad_value_is_refused(monkeypatch, tmp_path, capsys):
    seen = {}

    def fake_run(methods, *args, sigma_k=None, **kw):
        seen.update(sigma_k=sigma_k)
        return {}

    monkeypatch.setattr(grasp_bench, "run", fake_run)
    assert main(["bench", "grasp", "--model", "fsg", "--sigma-k", "1.5", "--out", str(tmp_path)]) == 0
    assert seen == {"sigma_k": 1.5}
    assert main(["bench", "grasp", "--model", "fsg", "--out", str(tmp_path)]) == 0
    assert seen == {"sigma_k": None}  # the executor's configured value
    seen.clear()
    assert main(["bench", "grasp", "--model", "fsg", "--sigma-k", "-1", "--out", str(tmp_path)]) == 2
    assert "--sigma-k must be a finite number >= 0, got -1.0" in capsys.readouterr().err and not seen
