"""The commands as a person runs them (real processes, files, Zenoh on loopback): the node from a
replay, the export, record, the printable board, calibrate from image files and from a replay,
and bad input that exits 2 with a message naming the file or option."""

from __future__ import annotations

import json
import os
import subprocess
import sys

import cv2
import numpy as np
import pytest
from fsg import keys
from fsg.camera.board import BoardSpec, render_view
from fsg.camera.calibration import board_pose, pose_difference, read_calibration
from fsg.frames import decode_frame

from .helpers import client_session, endpoint, query_frame, wait_until
from .test_calibration import INTR, camera_pose

FSG = [sys.executable, "-m", "fsg.cli"]
ENV = {**os.environ, "OMP_NUM_THREADS": "1"}


def fsg(*args, timeout=120):
    return subprocess.run(FSG + [str(a) for a in args], capture_output=True, text=True, timeout=timeout, env=ENV)


def test_camera_run_replay_serves_frames_then_stops(replay_dir):
    ep = endpoint()
    proc = subprocess.Popen(FSG + ["camera", "run", "--driver", "replay", str(replay_dir), "--cell", "c9", "--id", "cam0",
                                   "--listen", ep, "--duration", "60"], stdout=subprocess.PIPE,
                            stderr=subprocess.STDOUT, text=True, env=ENV)
    try:
        s = client_session(ep)
        try:
            got = [None]

            def ask():
                got[0] = query_frame(s, keys.camera_frame("c9", "cam0"), timeout=1.0)[0]
                return got[0] is not None
            assert wait_until(ask, 60.0, 0.2)
            f = decode_frame(got[0])
            assert f.camera_id == "cam0" and f.rgb.shape == (48, 64, 3)
        finally:
            s.close()
    finally:
        proc.terminate()
        out = proc.communicate(timeout=30)[0]
    assert proc.returncode == 0, out
    assert "camera cam0: streaming: replay" in out and "stopped after" in out


def test_camera_run_bad_input_exits_2_with_the_reason(tmp_path, replay_dir):
    r = fsg("camera", "run", "--driver", "replay")
    assert r.returncode == 2 and "needs the recorded directory" in r.stderr
    r = fsg("camera", "run", "--driver", "replay", tmp_path / "none", "--listen", endpoint(), "--duration", "20")
    assert r.returncode == 2 and "replay directory not found" in r.stderr and "Traceback" not in r.stderr
    bad = tmp_path / "calib.json"
    bad.write_text("{}")
    r = fsg("camera", "run", "--driver", "replay", replay_dir, "--calibration", bad)
    assert r.returncode == 2 and "calib.json: T_world_camera missing" in r.stderr


def test_export_replay_and_record(generated_data, tmp_path):
    out = tmp_path / "rep"
    r = fsg("camera", "export-replay", generated_data, out, "--limit", "1", "--fps", "5")
    assert r.returncode == 0 and "wrote 1 frames" in r.stdout
    assert sorted(p.name for p in out.iterdir()) == ["000000", "replay.json"]
    r = fsg("camera", "export-replay", tmp_path, tmp_path / "x")
    assert r.returncode == 2 and "not a dataset directory" in r.stderr
    # record that replay back from a node over Zenoh
    from fsg.camera.node import CameraNode
    from fsg.camera.replay import ReplaySource, read_frame_dir

    from .helpers import node_conf
    ep = endpoint()
    with CameraNode(ReplaySource(out), "cell1", "sim0", node_conf(ep)) as node:
        assert node.wait_streaming(10.0)
        r = fsg("camera", "record", tmp_path / "rec", "--id", "sim0", "--connect", ep, "--frames", "2",
                "--interval", "0")
    assert r.returncode == 0, r.stderr
    a, b = read_frame_dir(out / "000000"), read_frame_dir(tmp_path / "rec" / "000001")
    assert np.array_equal(a.rgb, b.rgb) and np.array_equal(a.depth, b.depth)
    r = fsg("camera", "record", tmp_path / "rec2", "--id", "nobody", "--connect", ep, "--frames", "1", "--timeout", "1")
    assert r.returncode == 1 and "no answer" in r.stderr


def test_board_then_calibrate_from_image_files(tmp_path):
    r = fsg("camera", "board", "--out", tmp_path / "board.png", "--dpi", "150")
    assert r.returncode == 0 and "400 x 250 mm" in r.stdout
    spec = BoardSpec()
    T_wc = camera_pose(0.95, 6.0, 0.02, 0.01, 15.0)
    T_wb = board_pose((0.01, -0.02, 0.001), 10.0, "centre", spec)
    T_cb = np.linalg.inv(T_wc) @ T_wb
    paths = []
    for i in range(3):
        p = tmp_path / f"view{i}.png"
        cv2.imwrite(str(p), cv2.cvtColor(render_view(spec, INTR.K, T_cb, (640, 480), noise_sigma=2, seed=i),
                                         cv2.COLOR_RGB2BGR))
        paths.append(p)
    cam = tmp_path / "camera.json"
    cam.write_text(json.dumps({"fx": INTR.fx, "fy": INTR.fy, "cx": INTR.cx, "cy": INTR.cy}))
    out = tmp_path / "cal.json"
    r = fsg("calibrate", *paths, "--camera", cam, "--board-file", tmp_path / "board.json", "--board-xyz",
            "0.01,-0.02,0.001", "--board-yaw-deg", "10", "--id", "cam0", "--out", out)
    assert r.returncode == 0, r.stderr
    assert "reprojection error: rms" in r.stdout and "view2.png: " in r.stdout
    mm, deg = pose_difference(read_calibration(out).T_world_camera, T_wc)
    assert mm < 2.0 and deg < 0.5
    # the same images against a wrong board: exit 2, the reason, no file
    r = fsg("calibrate", *paths, "--camera", cam, "--dictionary", "DICT_6X6_250", "--out", tmp_path / "no.json")
    assert r.returncode == 2 and "no image shows at least 6 points" in r.stderr and not (tmp_path / "no.json").exists()
    # a reprojection threshold it cannot meet: exit 1, no file
    r = fsg("calibrate", *paths, "--camera", cam, "--max-rms-px", "0.001", "--out", tmp_path / "no.json")
    assert r.returncode == 1 and "no file written" in r.stderr and not (tmp_path / "no.json").exists()


@pytest.mark.parametrize("args, match", [
    ([], "exactly one of"),
    (["x.png"], "need the intrinsics: --camera"),
    (["x.png", "--camera", "nope.json"], "nope.json: missing"),
    (["--replay", "nodir"], "nodir: replay directory not found"),
    (["--replay", ".", "--squares", "8by5"], "--squares must look like 8x5"),
    (["--replay", ".", "--board-xyz", "1,2"], "--board-xyz needs 3 numbers"),
    (["--replay", ".", "--board-file", "nob.json"], "nob.json: board file missing"),
    (["--replay", ".", "--marker-mm", "60"], "marker_m .* must be smaller"),
])
def test_calibrate_bad_input_exits_2(tmp_path, args, match):
    import re
    r = subprocess.run(FSG + ["calibrate"] + args, capture_output=True, text=True, timeout=60, env=ENV, cwd=tmp_path)
    assert r.returncode == 2 and re.search(match, r.stderr), r.stderr
    assert "Traceback" not in r.stderr


def test_calibrate_from_a_replay_directory_and_the_node_uses_the_file(tmp_path):
    from fsg.camera.replay import write_frame
    from fsg.frames import RGBDFrame
    spec = BoardSpec()
    T_wc = camera_pose(1.0, 0.0, 0.0, 0.0, 20.0)
    T_wb = board_pose((0, 0, 0), 0.0, "centre", spec)
    rgb = render_view(spec, INTR.K, np.linalg.inv(T_wc) @ T_wb, (640, 480), noise_sigma=2)
    rep = tmp_path / "rep"
    for i in range(2):
        write_frame(rep / f"{i:02d}", RGBDFrame(rgb, np.full((480, 640), 1000, np.uint16), INTR), stamp_ns=i + 1)
    out = tmp_path / "cal.json"
    r = fsg("calibrate", "--replay", rep, "--id", "cam0", "--out", out)
    assert r.returncode == 0, r.stderr
    mm, deg = pose_difference(read_calibration(out).T_world_camera, T_wc)
    assert mm < 2.0 and deg < 0.5
    ep = endpoint()
    proc = subprocess.Popen(FSG + ["camera", "run", "--driver", "replay", str(rep), "--fps", "5", "--calibration", str(out),
                                   "--listen", ep], stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, env=ENV)
    try:
        s = client_session(ep)
        try:
            got = [None]

            def ask():
                got[0] = query_frame(s, keys.camera_frame("cell1", "cam0"), timeout=1.0)[0]
                return got[0] is not None
            assert wait_until(ask, 60.0, 0.2)
        finally:
            s.close()
    finally:
        proc.terminate()
        proc.communicate(timeout=30)
    assert np.allclose(decode_frame(got[0]).T_world_camera, read_calibration(out).T_world_camera)
