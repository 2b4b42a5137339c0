"""`fsg executor run --adapter sim --objects-file FILE`: the scene and the sim reset (over Zenoh)
drop user objects by name; a bad file stops the executor before anything runs."""

from __future__ import annotations

from pathlib import Path

import pytest

EXAMPLE = Path(__file__).parents[1] / "sim" / "user_objects_example" / "objects.yaml"


def test_run_options_build_a_sim_adapter_with_the_user_objects():
    from fsg.cli import build_parser
    from fsg_executor.cli import build_adapter, build_config

    args = build_parser().parse_args(["executor", "run", "--adapter", "sim", "--objects-file", str(EXAMPLE),
                                      "--scene", "steel_can,box", "--seed", "4"])
    cfg = build_config(args)
    assert cfg.sim.objects_file == str(EXAMPLE)
    adapter = build_adapter(cfg)
    try:
        assert sorted(adapter.user_objects) == ["clear_case", "plastic_cup", "steel_can"]
        specs = [adapter.world.object_spec(b) for b in adapter.world.object_ids]
        assert [s.shape_id for s in specs][0] == "user/steel_can" and specs[1].family == "box"
        objs = adapter.reset_scene(["clear_case", "coin"], seed=1)
        assert [o["shape_id"] for o in objs][0] == "user/clear_case" and objs[1]["family"] == "coin"
        assert objs[0]["categories"] == ["transparent"] and len(adapter.world.object_ids) == 2
        with pytest.raises(ValueError, match=r"'mug2'.*nor a user object \(clear_case, plastic_cup, steel_can\)"):
            adapter.reset_scene(["mug2"])
    finally:
        adapter.disconnect()


def test_reset_queryable_accepts_user_object_names(cell):
    from fsg.sim.user_objects import load_objects_file

    cell.adapter.user_objects = {s.family: s for s in load_objects_file(EXAMPLE)}
    objs = cell.client.reset_scene("exec1", ["plastic_cup", "steel_can"], seed=2)
    assert [o["shape_id"] for o in objs] == ["user/plastic_cup", "user/steel_can"]
    assert cell.client.state("exec1")[0].objects_on_table == 2
    with pytest.raises(RuntimeError, match="no object family 'teapot'"):
        cell.client.reset_scene("exec1", ["teapot"])


def test_a_bad_objects_file_stops_the_executor_before_anything_runs(tmp_path, capsys):
    from fsg.cli import main

    bad = tmp_path / "objects.yaml"
    bad.write_text("- {name: mug2, mesh: mug.obj, material: glas}\n")
    rc = main(["executor", "run", "--adapter", "sim", "--objects-file", str(bad), "--journal",
               str(tmp_path / "j.sqlite"), "--listen", "tcp/127.0.0.1:1"])
    err = capsys.readouterr().err
    assert rc == 2
    assert "objects[0] 'mug2': mesh: no such file 'mug.obj'" in err
    assert "objects[0] 'mug2': material: unknown 'glas'; one of" in err
    assert not (tmp_path / "j.sqlite").exists()
