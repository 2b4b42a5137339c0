"""Benchmark plumbing: seeded trials, summaries, Markdown tables, plots and contact sheets."""

import json
from dataclasses import dataclass

import numpy as np
import pytest
from fsg.bench.report import markdown_table, write_json
from fsg_tools.bench.grasp_bench import contact_sheet, plot, table_categories, table_one
from fsg_tools.bench.trials import make_trials, summarise


@dataclass(frozen=True)
class Spec:
    shape_id: str
    family: str


SPECS = [Spec(f"obj{i}", "glass" if i % 2 else "coin") for i in range(4)]


def test_trials_deterministic_and_shared_by_methods():
    a = make_trials(SPECS, 3, seed=5)
    b = make_trials(SPECS, 3, seed=5)
    assert a == b and len(a) == 12
    assert [t.rng().random() for t in a] == [t.rng().random() for t in b]
    c = make_trials(SPECS, 3, seed=6)
    assert [t.rng().random() for t in a] != [t.rng().random() for t in c]
    only = make_trials(SPECS, 2, seed=5, objects=["coin"])
    assert {t.shape_id for t in only} == {"obj0", "obj2"}
    with pytest.raises(ValueError):
        make_trials(SPECS, 1, seed=0, objects=["nothing"])


def _records():
    return [
        {"success": True, "categories": ["transparent"], "reason": "", "inference_ms": 10.0},
        {"success": False, "categories": ["transparent", "flat"], "reason": "slipped", "inference_ms": 12.0},
        {"success": True, "categories": ["opaque"], "reason": "", "inference_ms": 11.0},
        {"success": False, "categories": ["flat"], "reason": "slipped", "inference_ms": 9.0},
    ]


def test_summarise_counts_each_category():
    s = summarise(_records())
    assert s["trials"] == 4 and s["successes"] == 2 and s["success_rate"] == 0.5
    assert s["by_category"]["transparent"] == {"attempts": 2, "successes": 1, "success_rate": 0.5}
    assert s["by_category"]["flat"]["success_rate"] == 0.0
    assert "specular" not in s["by_category"]
    assert s["failure_reasons"] == {"slipped": 2}
    assert summarise([{**_records()[1], "reason": "grasp.width_m: 121.6 mm outside"}])["failure_reasons"] == {
        "grasp.width_m: # mm outside": 1}
    assert s["inference_ms_mean"] == pytest.approx(10.5)


def test_tables_plot_and_sheet(tmp_path):
    res = {"FSG": summarise(_records())}
    t1 = table_one(res)
    assert "| FSG | 4 | 2 | 50 | 0.011 |" in t1
    assert "50 (1/2)" in table_categories(res)
    plot(res, tmp_path / "p.png")
    assert (tmp_path / "p.png").stat().st_size > 1000
    fail = {"_frame_rgb": np.zeros((480, 640, 3), np.uint8), "method": "FSG", "object": "x", "reason": "slipped",
            "pixel": {"x": 320, "y": 240, "angle_rad": 0.3, "width_px": 40}}
    assert contact_sheet([fail, fail], tmp_path / "s.png")
    assert not contact_sheet([], tmp_path / "none.png")


def test_markdown_and_json(tmp_path):
    assert markdown_table(["a", "b"], [[1, 2]]).splitlines() == ["| a | b |", "|---|---|", "| 1 | 2 |"]
    p = write_json(tmp_path / "x" / "r.json", {"success_rate": 0.5})
    d = json.loads(p.read_text())
    assert d["success_rate"] == 0.5 and d["machine"]["cores"] >= 1


def test_merge_refuses_different_seeds_and_combines_methods(tmp_path):
    from fsg_tools.bench.grasp_bench import merge

    def run(seed, method):
        p = tmp_path / f"{method}-{seed}.json"
        p.write_text(json.dumps({"seed": seed, "trials_per_object": 5, "objects": 24,
                                 "methods": {method: summarise(_records())}}))
        return str(p)

    res = merge([run(0, "FSG"), run(0, "Depth-based GG-CNN2")], str(tmp_path / "out"))
    assert set(res) == {"FSG", "Depth-based GG-CNN2"}
    text = (tmp_path / "out" / "grasp_bench.md").read_text()
    assert "| FSG | 4 | 2 | 50 |" in text and "slipped" in text
    with pytest.raises(ValueError, match="differ"):
        merge([run(0, "FSG"), run(1, "FSG")], str(tmp_path / "out2"))
