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
