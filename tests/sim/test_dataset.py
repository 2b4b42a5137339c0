"""Dataset files: CLI generate / preview / stats, determinism, resume, reader fields."""

import json

import numpy as np
import pytest
from fsg.cli import main
from fsg.sim.dataset import generate
from fsg.sim.dataset_files import DatasetError
from fsg.sim.dataset_reader import SCENE_FIELDS, load_dataset, scene_camera


def test_reader_fields_and_shapes(tiny_dataset):
    ds = load_dataset(tiny_dataset)
    assert len(ds) == 3 and len(ds.shards) == 2
    s = ds[2]
    assert set(SCENE_FIELDS) <= set(s)
    assert s["rgb"].shape == (480, 640, 3) and s["rgb"].dtype == np.uint8
    assert s["depth"].dtype == np.float32 and s["depth_ideal"].shape == (480, 640)
    assert s["seg"].dtype == np.int32 and s["seg"].min() == -1
    n = len(s["rects"])
    assert n > 0 and s["rects"].shape == (n, 4, 2) and s["grasp_heights"].shape == (n,)
    assert s["grasp_object"].max() < len(s["objects"])
    for o in s["objects"]:
        assert {"shape_id", "material", "categories", "family", "optical"} <= set(o)
        assert o["shape_id"].startswith("test/")
    assert s["split"] == "test" and s["seed"] == 7 and s["scene_index"] == 2 and s["sensor"] == "fuzzy"
    cam = scene_camera(s)
    assert np.allclose(cam.T_world_camera[:3, 3], [0, 0, 1.0])
    # labels sit on their object
    for i in range(n):
        x, y = np.round(s["grasp_centres"][i]).astype(int)
        assert (s["seg"][y - 2:y + 3, x - 2:x + 3] == s["grasp_object"][i]).any()


def test_generation_is_deterministic_and_resumable(tmp_path, tiny_dataset):
    a = tmp_path / "a"
    generate(a, 3, split="test", seed=7, shard_size=2, progress=False)
    ref, new = load_dataset(tiny_dataset), load_dataset(a)
    for i in range(3):
        for k in ("rgb", "depth", "depth_ideal", "seg", "rects", "grasp_heights"):
            assert np.array_equal(ref[i][k], new[i][k]), (i, k)
    # resume: a missing shard is regenerated identically, complete ones are skipped
    (a / "shard_00001.npz").unlink()
    r = generate(a, 3, split="test", seed=7, shard_size=2, progress=False)
    assert r["generated"] == 1 and r["skipped"] == 2
    assert np.array_equal(load_dataset(a)[2]["depth"], ref[2]["depth"])
    with pytest.raises(DatasetError, match="seed"):
        generate(a, 3, split="test", seed=8, shard_size=2, progress=False)


def test_other_seed_differs(tmp_path):
    generate(tmp_path / "b", 1, split="train", seed=1, progress=False)
    generate(tmp_path / "c", 1, split="train", seed=2, progress=False)
    assert not np.array_equal(load_dataset(tmp_path / "b")[0]["depth"], load_dataset(tmp_path / "c")[0]["depth"])


def test_cli_preview_and_stats(tiny_dataset, tmp_path, capsys):
    png = tmp_path / "sheet.png"
    assert main(["data", "preview", str(tiny_dataset), "--out", str(png), "--scenes", "3"]) == 0
    import cv2

    img = cv2.imread(str(png))
    assert img.shape == (900, 1200, 3)
    js = tmp_path / "stats.json"
    assert main(["data", "stats", str(tiny_dataset), "--json", str(js)]) == 0
    st = json.loads(js.read_text())
    for c in ("transparent", "specular", "flat", "small", "opaque"):
        assert {"missing_fraction", "error_over_10mm_fraction", "median_abs_error_mm"} <= set(st[c])
    assert "missing_fraction" in capsys.readouterr().out


def test_cli_errors_are_clear(tmp_path, capsys):
    assert main(["data", "stats", str(tmp_path / "nothing")]) == 2
    assert "manifest" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        main(["data", "generate", "--out", str(tmp_path / "x"), "--scenes", "0"])
