"""User objects (`fsg.sim.user_objects`): real files (tests/sim/user_objects_example: an OBJ in
millimetres, an OBJ in metres and a URDF pointing to it), real PyBullet."""

import json
import shutil
from pathlib import Path

import numpy as np
import pytest
from fsg.sim.user_objects import ObjectsFileError, load_objects_file

EXAMPLE = Path(__file__).parent / "user_objects_example"


def test_loads_obj_and_urdf_objects_from_yaml_and_json():
    specs = load_objects_file(EXAMPLE / "objects.yaml")
    assert [s.shape_id for s in specs] == ["user/clear_case", "user/steel_can", "user/plastic_cup"]
    case, can, cup = specs
    # OBJ in millimetres, scale 0.001; mass = closed-mesh volume x clear plastic's 1200 kg/m^3
    assert case.dims == pytest.approx((0.04, 0.03, 0.06)) and case.mass == pytest.approx(0.04 * 0.03 * 0.06 * 1200)
    assert case.categories == {"transparent"} and case.split == "user" and case.family == "clear_case"
    # URDF: the first link's visual mesh turned 90 deg about x (a lying can), its inertial mass
    assert can.dims == pytest.approx((0.05, 0.08, 0.05), abs=1e-6) and can.mass == pytest.approx(0.12)
    assert can.categories == {"specular"} and Path(can.parts[0].mesh).name == "cylinder.obj"
    assert cup.mass == 0.05 and cup.upright_prob == 0.5 and cup.categories == {"opaque"}
    assert [s.shape_id for s in load_objects_file(EXAMPLE / "objects.json")] == ["user/clear_case", "user/steel_can"]
    assert load_objects_file(EXAMPLE / "objects.json")[1] == can


def test_user_objects_rest_on_the_table_in_pybullet(world):
    specs = load_objects_file(EXAMPLE / "objects.yaml")
    world.reset()
    ids = world.spawn(specs, np.random.default_rng(0))
    for b, s in zip(ids, specs, strict=True):
        (x, y, z), _ = world.object_pose(b)
        assert abs(x) <= 0.15 and abs(y) <= 0.15, s.shape_id
        assert min(s.dims) / 2 - 0.003 <= z <= max(s.dims) / 2 + 0.003, (s.shape_id, z)
    _, _, seg = world.render()
    assert all((seg == b).sum() > 50 for b in ids)  # all three seen by the camera


def _write(tmp_path, entries, name="objects.yaml"):
    for f in ("box_mm.obj", "cylinder.obj", "cylinder.urdf"):
        shutil.copy(EXAMPLE / f, tmp_path / f)
    p = tmp_path / name
    p.write_text(json.dumps(entries))  # JSON is YAML too
    return p


BOX = {"name": "b", "mesh": "box_mm.obj", "scale": 0.001, "material": "plastic"}


@pytest.mark.parametrize("entry, message", [
    ({**BOX, "mesh": "nope.obj"}, "objects[0] 'b': mesh: no such file 'nope.obj'"),
    ({**BOX, "mesh": "garbage.obj"}, "objects[0] 'b': mesh: cannot read garbage.obj: line 2: could not convert"),
    ({**BOX, "mesh": "points.obj"}, "objects[0] 'b': mesh: points.obj has 4 vertices and 0 faces"),
    ({**BOX, "mesh": "box.stl"}, "objects[0] 'b': mesh: 'box.stl' is neither an OBJ (.obj) nor a URDF"),
    ({**BOX, "mesh": "nomesh.urdf"}, "objects[0] 'b': mesh: the first link 'l' of URDF 'nomesh.urdf' has no visual"),
    ({**BOX, "mesh": None}, "objects[0] 'b': mesh: missing"),
    ({**BOX, "material": "glas"}, "objects[0] 'b': material: unknown 'glas'; one of aluminium, brass, "),
    ({**BOX, "material": None}, "objects[0] 'b': material: missing; one of aluminium"),
    ({**BOX, "scale": 0}, "objects[0] 'b': scale: a positive number or [sx, sy, sz] expected, got 0"),
    ({**BOX, "scale": "big"}, "objects[0] 'b': scale: a positive number or [sx, sy, sz] expected, got 'big'"),
    ({**BOX, "scale": [0.001, -1, 0.001]}, "objects[0] 'b': scale: a positive number expected, got -1"),
    ({**BOX, "mass_kg": 0}, "objects[0] 'b': mass_kg: a positive mass in kg expected, got 0"),
    ({**BOX, "mass_kg": "heavy"}, "objects[0] 'b': mass_kg: a positive mass in kg expected, got 'heavy'"),
    ({**BOX, "upright_prob": 2}, "objects[0] 'b': upright_prob: a probability 0..1 expected, got 2"),
    ({**BOX, "name": None}, "objects[0]: name: missing"),
    ({**BOX, "name": "my mug"}, "objects[0] 'my mug': name: 'my mug': 1-64 letters"),
    ({**BOX, "name": "glass"}, "objects[0] 'glass': name: 'glass' is a built-in object family"),
    ({**BOX, "scale": 0.005}, "objects[0] 'b': mesh: too large for the hand: narrowest horizontal width 0.150 m > "
                              "the 0.10 m opening (check scale"),
    ({**BOX, "scale": 1}, "objects[0] 'b': mesh: too large for the hand: narrowest horizontal width 30.000 m"),
    ({**BOX, "mesh": "cylinder.obj", "scale": [1, 1, 2.5]}, "objects[0] 'b': mesh: too tall for the hand: 0.200 m"),
    ({**BOX, "scale": 0.00001}, "objects[0] 'b': mesh: too small: 0.40 x 0.30 x 0.60 mm"),
    ({**BOX, "materail": "glass"}, "objects[0] 'b': materail: unknown field; known: name, mesh, scale"),
])
def test_rejects_each_kind_of_bad_entry_naming_object_and_field(tmp_path, entry, message):
    (tmp_path / "garbage.obj").write_text("v 0 0 0\nv 1 x 2\nf 1 2 1\n")
    (tmp_path / "points.obj").write_text("v 0 0 0\nv 1 0 0\nv 0 1 0\nv 0 0 1\n")
    (tmp_path / "box.stl").write_text("solid x\nendsolid x\n")
    (tmp_path / "nomesh.urdf").write_text('<robot name="r"><link name="l"><visual><geometry><box size="1 1 1"/>'
                                          "</geometry></visual></link></robot>")
    with pytest.raises(ObjectsFileError) as exc:
        load_objects_file(_write(tmp_path, [entry]))
    assert message in str(exc.value), str(exc.value)
    assert len(exc.value.problems) == 1, exc.value.problems


def test_duplicate_names_and_all_problems_of_a_file_together(tmp_path):
    p = _write(tmp_path, [BOX, {**BOX, "material": "glas", "mass_kg": -1}, dict(BOX)])
    with pytest.raises(ObjectsFileError) as exc:
        load_objects_file(p)
    assert exc.value.problems == [
        "objects[1] 'b': material: unknown 'glas'; one of aluminium, brass, cardboard, ceramic, chrome, clear_plastic, "
        "glass, paper, plastic, rubber, steel, wood",
        "objects[1] 'b': mass_kg: a positive mass in kg expected, got -1",
        "objects[1] 'b': name: duplicate 'b' (also objects[0])",
        "objects[2] 'b': name: duplicate 'b' (also objects[0])",
    ]
    assert str(p) in str(exc.value)


def test_urdf_mesh_problems(tmp_path):
    _write(tmp_path, [])
    (tmp_path / "pkg.urdf").write_text('<robot name="r"><link name="l"><visual><geometry>'
                                       '<mesh filename="package://x/m.obj"/></geometry></visual></link></robot>')
    (tmp_path / "broken.urdf").write_text("<robot><link")
    for mesh, msg in (("pkg.urdf", "a path relative to the URDF expected"), ("broken.urdf", "cannot parse URDF")):
        with pytest.raises(ObjectsFileError, match=msg):
            load_objects_file(_write(tmp_path, [{**BOX, "mesh": mesh}]))


def test_bad_files(tmp_path):
    with pytest.raises(ObjectsFileError, match="cannot read"):
        load_objects_file(tmp_path / "missing.yaml")
    for name, text, message in (("bad.yaml", "- name: [unclosed\n", "not valid YAML"),
                                ("bad.json", '{"name": ', "not valid JSON"),
                                ("map.json", '{"name": "x"}', "expected a list of objects, got dict"),
                                ("empty.json", "[]", "no objects")):
        (tmp_path / name).write_text(text)
        with pytest.raises(ObjectsFileError, match=message):
            load_objects_file(tmp_path / name)


def test_yaml_numbers_and_urdf_scale(tmp_path):
    """YAML 1.1 reads `1e-3` as a string: taken as the number; a URDF's mesh scale multiplies it."""
    _write(tmp_path, [])
    (tmp_path / "half.urdf").write_text(
        '<robot name="r"><link name="l"><collision><geometry><mesh filename="box_mm.obj" scale="0.5 0.5 0.5"/>'
        "</geometry></collision></link></robot>")
    (tmp_path / "o.yaml").write_text("- {name: half_box, mesh: half.urdf, scale: 1e-3, material: wood}\n")
    (spec,) = load_objects_file(tmp_path / "o.yaml")
    assert spec.dims == pytest.approx((0.02, 0.015, 0.03)) and spec.categories == {"small"}
    assert spec.mass == pytest.approx(0.02 * 0.015 * 0.03 * 600)
