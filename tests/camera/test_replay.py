"""The replay layout on real files: reading, writing, rates, the export from `fsg data generate`
output, and bad input that must name the file or field."""

from __future__ import annotations

import json
import time

import numpy as np
import pytest
from fsg.camera.replay import ReplaySource, export_dataset, list_frames, read_frame_dir, write_frame
from fsg.camera.source import CameraInputError, FrameSource

from .helpers import synthetic_frames


def test_write_then_read_round_trips_every_field(tmp_path):
    f = synthetic_frames(1)[0]
    write_frame(tmp_path / "0", f, stamp_ns=123)
    g = read_frame_dir(tmp_path / "0", "cam0")
    assert np.array_equal(g.rgb, f.rgb) and np.array_equal(g.depth, f.depth) and g.depth.dtype == np.uint16
    assert (g.intrinsics.fx, g.intrinsics.fy, g.intrinsics.cx, g.intrinsics.cy) == (60.0, 61.0, 31.5, 23.5)
    assert g.intrinsics.depth_scale == 0.001 and (g.intrinsics.width, g.intrinsics.height) == (64, 48)
    assert np.allclose(g.T_world_camera, f.T_world_camera) and g.table_plane == (0.0, 0.0, -1.0, 1.0)
    assert g.stamp_ns == 123 and g.camera_id == "cam0"
    cam = json.loads((tmp_path / "0" / "camera.json").read_text())
    from fsg.schemas import CameraInfo
    CameraInfo.model_validate(cam)  # the POST /grasp camera JSON
    assert g.depth_filtered is False and "depth_filtered" not in cam


def test_a_device_filtered_recording_keeps_its_flag(tmp_path):
    f = synthetic_frames(1)[0]
    f.depth_filtered = True
    write_frame(tmp_path / "0", f)
    assert json.loads((tmp_path / "0" / "camera.json").read_text())["depth_filtered"] is True
    assert read_frame_dir(tmp_path / "0").depth_filtered is True


def test_float_depth_is_stored_in_depth_scale_units(tmp_path):
    from fsg.frames import RGBDFrame
    f = synthetic_frames(1)[0]
    d = np.full(f.depth.shape, 0.8004, np.float32)
    d[0, :3] = [np.nan, -1.0, 70.0]  # invalid, negative, beyond uint16 * 1 mm
    write_frame(tmp_path / "0", RGBDFrame(f.rgb, d, f.intrinsics))
    g = read_frame_dir(tmp_path / "0")
    assert g.depth[1, 1] == 800 and list(g.depth[0, :3]) == [0, 0, 0]
    assert g.T_world_camera is None and g.table_plane is None


def test_replay_plays_in_name_order_at_the_stamps_rate_and_loops(replay_dir):
    src = ReplaySource(replay_dir, camera_id="cam0")
    assert isinstance(src, FrameSource)
    src.open()
    assert src.period_s == pytest.approx(0.05)
    t0 = time.monotonic()
    reds = [int(src.read(1.0).rgb[0, 0, 0]) for _ in range(7)]
    dt = time.monotonic() - t0
    assert reds == [0, 40, 80, 0, 40, 80, 0]
    assert 0.28 <= dt <= 1.0  # 6 intervals of 50 ms after the first frame
    assert "3 frames at 20 Hz" in src.describe()


def test_replay_fps_override_and_replay_json(replay_dir):
    for d in list_frames(replay_dir):  # without stamps: replay.json's fps
        cam = json.loads((d / "camera.json").read_text())
        cam.pop("stamp_ns")
        (d / "camera.json").write_text(json.dumps(cam))
    (replay_dir / "replay.json").write_text(json.dumps({"fps": 40}))
    src = ReplaySource(replay_dir)
    src.open()
    assert src.period_s == pytest.approx(0.025)
    src = ReplaySource(replay_dir, fps=5)
    src.open()
    assert src.period_s == pytest.approx(0.2)


def test_replay_without_loop_ends(replay_dir):
    src = ReplaySource(replay_dir, fps=100, loop=False)
    src.open()
    for _ in range(3):
        src.read(1.0)
    with pytest.raises(EOFError):
        src.read(1.0)


@pytest.mark.parametrize("breakage, expected", [
    (lambda d: (d / "0001" / "depth.png").unlink(), "0001: missing depth.png"),
    (lambda d: (d / "0001" / "camera.json").write_text("{"), "0001/camera.json: not a JSON file"),
    (lambda d: (d / "0001" / "camera.json").write_text('{"fx": -1, "fy": 1, "cx": 0, "cy": 0}'),
     "0001/camera.json: fx:"),
    (lambda d: (d / "0001" / "camera.json").write_text('{"fy": 1, "cx": 0, "cy": 0}'), "0001/camera.json: fx:"),
    (lambda d: (d / "0001" / "camera.json").write_text(
        '{"fx": 1, "fy": 1, "cx": 0, "cy": 0, "T_world_camera": [[1,0,0,0],[0,1,0,0],[0,0,1,0]]}'),
     "T_world_camera"),
    (lambda d: (d / "0001" / "camera.json").write_text('{"fx": 1, "fy": 1, "cx": 0, "cy": 0, "stamp_ns": "x"}'),
     "stamp_ns"),
    (lambda d: (d / "replay.json").write_text('{"fps": -2}'), "replay.json: fps"),
])
def test_bad_recordings_name_the_file_and_field(replay_dir, breakage, expected):
    if "replay.json" in expected:  # replay.json counts only without stamps
        for d in list_frames(replay_dir):
            cam = json.loads((d / "camera.json").read_text())
            cam.pop("stamp_ns")
            (d / "camera.json").write_text(json.dumps(cam))
    breakage(replay_dir)
    with pytest.raises(CameraInputError, match=expected.replace("/", ".")):
        ReplaySource(replay_dir).open()


def test_bad_images_name_the_file(replay_dir):
    import cv2
    d = replay_dir / "0000"
    (d / "rgb.png").write_bytes(b"not a png")
    with pytest.raises(CameraInputError, match="0000.rgb.png: not a readable image"):
        read_frame_dir(d)
    cv2.imwrite(str(d / "rgb.png"), np.zeros((48, 64, 3), np.uint8))
    cv2.imwrite(str(d / "depth.png"), np.zeros((48, 64), np.uint8))
    with pytest.raises(CameraInputError, match="depth.png: must be 16-bit"):
        read_frame_dir(d)
    cv2.imwrite(str(d / "depth.png"), np.zeros((40, 64), np.uint16))
    with pytest.raises(CameraInputError, match="differs from rgb.png"):
        read_frame_dir(d)


def test_empty_or_missing_directory(tmp_path):
    with pytest.raises(CameraInputError, match="not found"):
        ReplaySource(tmp_path / "nope").open()
    with pytest.raises(CameraInputError, match="no frame sub-directories"):
        ReplaySource(tmp_path).open()


def test_export_from_generated_data(generated_data, tmp_path):
    from fsg.sim.dataset_reader import load_dataset
    out = tmp_path / "rep"
    assert export_dataset(generated_data, out, fps=4) == 2
    frames = list_frames(out)
    assert [p.name for p in frames] == ["000000", "000001"]
    scene = load_dataset(generated_data)[1]
    g = read_frame_dir(frames[1])
    assert np.array_equal(g.rgb, scene["rgb"])
    valid = scene["depth"] > 0
    assert np.abs(g.depth_m()[valid] - scene["depth"][valid]).max() <= 0.0005 + 1e-6  # 1 mm units, rounded
    assert np.allclose(g.T_world_camera, scene["T_world_camera"])
    src = ReplaySource(out)
    src.open()
    assert src.period_s == pytest.approx(0.25)


def test_export_bad_input(tmp_path):
    with pytest.raises(CameraInputError, match="not a dataset directory"):
        export_dataset(tmp_path, tmp_path / "o")
    with pytest.raises(CameraInputError, match="fps"):
        export_dataset(tmp_path, tmp_path / "o", fps=0)
