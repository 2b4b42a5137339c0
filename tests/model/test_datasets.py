"""Cornell and Jacquard readers on small files written here (cv2 tiff/png)."""

import math

import cv2
import numpy as np
import pytest
from fsg.train.datasets import (
    detect_format,
    iter_dataset,
    read_cornell_rects,
    read_jacquard_rects,
    shift_rects,
)


def _write_rgb(path, rgb):
    cv2.imwrite(str(path), cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR))


def test_cornell_tiff_and_pcd_variants(tmp_path):
    rgb = np.zeros((480, 640, 3), np.uint8)
    rgb[200:260, 300:340] = (10, 200, 30)
    depth = np.full((480, 640), 0.6, np.float32)
    depth[200:260, 300:340] = 0.55
    depth[0:5, 0:5] = 0  # invalid, inpainted
    a = tmp_path / "01"
    a.mkdir()
    _write_rgb(a / "pcd0100r.png", rgb)
    cv2.imwrite(str(a / "pcd0100d.tiff"), depth)
    # rectangle: corners (x y); the first edge is the opening (GG-CNN convention)
    (a / "pcd0100cpos.txt").write_text("300 230\n340 230\n340 240\n300 240\nNaN NaN\n1 1\n2 2\n3 3\n")
    # PCD variant of a second scene: header + points "x y z rgb index" in mm
    lines = ["# .PCD v.7", "FIELDS x y z rgb index", "POINTS 2"]
    for idx in (230 * 640 + 320, 100 * 640 + 100):
        lines.append(f"0 0 {550.0 if idx == 230 * 640 + 320 else 600.0} 0 {idx}")
    (a / "pcd0101.txt").write_text("\n".join(lines) + "\n")
    _write_rgb(a / "pcd0101r.png", rgb)
    (a / "pcd0101cpos.txt").write_text("300 230\n340 230\n340 240\n300 240\n")
    assert detect_format(tmp_path) == "cornell"
    rects = read_cornell_rects(a / "pcd0100cpos.txt")
    assert len(rects) == 1 and abs(rects[0].width - 40) < 1e-9
    s0, s1 = list(iter_dataset(tmp_path))
    assert s0.rgb.shape == (300, 300, 3) and s0.depth.shape == (300, 300)
    assert np.all(s0.depth > 0)
    cx, cy = s0.rects[0].center
    assert (cx, cy) == (320 - 170, 235 - 90)
    assert abs(float(s0.depth[int(cy), int(cx)]) - 0.55) < 0.01
    assert tuple(s0.rgb[int(cy), int(cx)]) == (10, 200, 30)
    assert s0.heights_m is None
    assert abs(float(s1.depth[230 - 90, 320 - 170]) - 0.55) < 1e-3  # from the PCD points


def test_jacquard_reader(tmp_path):
    rgb = np.zeros((1024, 1024, 3), np.uint8)
    rgb[400:600, 480:540] = 255
    depth = np.full((1024, 1024), 1.5, np.float32)
    _write_rgb(tmp_path / "1_abc_RGB.png", rgb)
    cv2.imwrite(str(tmp_path / "1_abc_perfect_depth.tiff"), depth)
    (tmp_path / "1_abc_grasps.txt").write_text("512;500;30.0;80;40\n")
    assert detect_format(tmp_path) == "jacquard"
    r = read_jacquard_rects(tmp_path / "1_abc_grasps.txt")[0]
    assert abs(r.angle - math.radians(-30)) < 1e-9  # clockwise as viewed -> our CCW convention
    # the opening runs at -30 deg: the first edge direction is (cos 30, +sin 30) in pixel y-down terms
    d = r.points[1] - r.points[0]
    assert d[1] > 0
    (s,) = list(iter_dataset(tmp_path))
    assert s.depth.shape == (300, 300) and abs(s.rects[0].width - 80 * 300 / 1024) < 1e-6
    cx, cy = s.rects[0].center
    assert abs(cx - 512 * 300 / 1024) < 1e-6 and abs(cy - 500 * 300 / 1024) < 1e-6


def test_shift_rects_and_bad_dir(tmp_path):
    from fsg.geometry import GraspRectangle

    r = shift_rects([GraspRectangle.from_grasp(200, 100, 0, 20, 10)], 170, 90)[0]
    assert r.center == (30.0, 10.0)
    import pytest

    with pytest.raises(FileNotFoundError, match="does not exist"):
        iter_dataset(tmp_path / "nope")


def test_cache_round_trip_and_a_stale_cache_is_made_again(tmp_path, caplog):
    import pickle

    from fsg.train.datasets import load_cache, load_samples_cached, save_cache

    from .toydata import toy_samples

    samples = toy_samples(2)
    path = tmp_path / "c.pkl"
    save_cache(samples, path)
    back = load_cache(path)
    assert [s.scene_id for s in back] == [s.scene_id for s in samples] and np.array_equal(back[0].depth, samples[0].depth)
    assert not list(tmp_path.glob("*.tmp"))
    with open(path, "wb") as f:  # a cache of the old format: a bare list of samples without glass masks
        pickle.dump(samples, f)
    assert load_cache(path) is None
    with pytest.raises(FileNotFoundError):  # stale: made again from the data, which is not there
        load_samples_cached(tmp_path / "missing", cache=path)
    assert "older version" in caplog.text
