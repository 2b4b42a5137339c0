"""The camera node for real over Zenoh (loopback peers, free ports, no multicast scouting): the
replay driver end to end (queryable, periodic puts, liveliness token), calibration override,
and errors as reply errors, never a hang."""

from __future__ import annotations

import threading

import numpy as np
import pytest
from fsg import keys
from fsg.camera.node import CameraNode
from fsg.camera.replay import ReplaySource
from fsg.camera.source import CameraInputError
from fsg.frames import decode_frame
from fsg.keys import camera_liveliness

from .helpers import client_session, endpoint, node_conf, query_frame, wait_until


def _alive(session, cell, cam) -> bool:
    return any(r.ok is not None for r in session.liveliness().get(camera_liveliness(cell, cam), timeout=1.0))


def test_replay_node_serves_latest_frame_puts_and_token(replay_dir):
    ep = endpoint()
    key = keys.camera_frame("cellA", "cam0")
    node = CameraNode(ReplaySource(replay_dir), "cellA", "cam0", node_conf(ep), publish_hz=10.0)
    with node:
        s = client_session(ep)
        try:
            got: list[bytes] = []
            lock = threading.Lock()

            def on_put(sample):
                with lock:
                    got.append(sample.payload.to_bytes())

            sub = s.declare_subscriber(key, on_put)
            assert node.wait_streaming(10.0)
            assert wait_until(lambda: _alive(s, "cellA", "cam0"), 5.0)
            payload, err = query_frame(s, key)
            assert err is None, err
            f = decode_frame(payload)
            assert f.camera_id == "cam0" and f.rgb.shape == (48, 64, 3) and f.depth.dtype == np.uint16
            assert (f.intrinsics.fx, f.intrinsics.fy, f.intrinsics.cx, f.intrinsics.cy) == (60.0, 61.0, 31.5, 23.5)
            assert f.intrinsics.depth_scale == 0.001
            assert np.allclose(f.T_world_camera, [[1, 0, 0, 0], [0, -1, 0, 0], [0, 0, -1, 1.0], [0, 0, 0, 1]])
            assert f.table_plane == (0.0, 0.0, -1.0, 1.0)
            assert int(f.rgb[0, 0, 0]) in (0, 40, 80) and f.depth[0, 0] == 0
            # the same frame through the cell's own client (fsg_executor.client.ExecutorClient.capture)
            from fsg_executor.client import ExecutorClient
            with ExecutorClient(cell="cellA", connect=[ep]) as c:
                g = c.capture("cam0", timeout=5.0)
            assert g.rgb.shape == (48, 64, 3)
            # periodic puts at ~10 Hz from a 20 Hz replay; all three recorded frames go round
            assert wait_until(lambda: len(got) >= 6, 5.0)
            with lock:
                reds = {int(decode_frame(p).rgb[0, 0, 0]) for p in got}
            assert reds <= {0, 40, 80} and len(reds) >= 2
            sub.undeclare()
        finally:
            s.close()
    assert not node.streaming and node.frames >= 6 and node.puts >= 6 and node.error is None
    s = client_session(ep)  # node gone: the token is withdrawn, nothing answers (no hang)
    try:
        assert not _alive(s, "cellA", "cam0")
        assert query_frame(s, key, timeout=1.0) == (None, None)
    finally:
        s.close()


def test_calibration_extrinsic_replaces_the_recorded_one(replay_dir):
    ep = endpoint()
    T = np.eye(4)
    T[:3, :3] = [[0, 1, 0], [1, 0, 0], [0, 0, -1]]
    T[:3, 3] = [0.1, -0.2, 0.9]
    node = CameraNode(ReplaySource(replay_dir), "cell1", "cam1", node_conf(ep), T_world_camera=T,
                      calib_intrinsics=(60.0, 61.0, 31.5, 23.5, 64, 48))
    with node:
        assert node.wait_streaming(10.0)
        s = client_session(ep)
        try:
            payload, err = query_frame(s, keys.camera_frame("cell1", "cam1"))
        finally:
            s.close()
    assert np.allclose(decode_frame(payload).T_world_camera, T)


def test_intrinsics_mismatch_with_the_calibration_warns(replay_dir, caplog_info):
    node = CameraNode(ReplaySource(replay_dir), "cell1", "cam2", node_conf(endpoint()),
                      calib_intrinsics=(600.0, 610.0, 320.0, 240.0, 640, 480))
    with node:
        assert node.wait_streaming(10.0)
    assert "recalibrate" in caplog_info.text


def test_a_broken_recording_stops_the_node_with_a_clear_error(replay_dir, caplog_info):
    ep = endpoint()
    (replay_dir / "0001" / "rgb.png").write_bytes(b"broken")  # open() checks the first frame only
    node = CameraNode(ReplaySource(replay_dir, fps=50), "cell1", "cam3", node_conf(ep))
    with node:
        assert wait_until(lambda: not node.running, 10.0)
        s = client_session(ep)
        try:
            payload, err = query_frame(s, keys.camera_frame("cell1", "cam3"))
        finally:
            s.close()
    assert payload is None and "0001/rgb.png: not a readable image" in err
    assert "0001/rgb.png" in node.error and "stopped" in caplog_info.text


def test_query_before_the_first_frame_is_a_reply_error(tmp_path):
    class Never:
        period_s = 0.1

        def open(self):
            from fsg.camera.source import CameraError
            raise CameraError("No device connected")

        def read(self, timeout_s):
            raise AssertionError

        def close(self):
            pass

        def describe(self):
            return "never"

    ep = endpoint()
    with CameraNode(Never(), "cell1", "cam4", node_conf(ep), reconnect_s=0.05, reconnect_max_s=0.1):
        s = client_session(ep)
        try:
            payload, err = query_frame(s, keys.camera_frame("cell1", "cam4"))
        finally:
            s.close()
    assert payload is None and err == "camera cam4: no frame (not streaming yet)"


def test_bad_node_arguments():
    with pytest.raises(ValueError, match="camera_id"):
        CameraNode(ReplaySource("."), "cell1", "a/b")
    with pytest.raises(CameraInputError, match="at most 8"):
        CameraNode(ReplaySource("."), "cell1", "camera_long")
    with pytest.raises(CameraInputError, match="publish_hz"):
        CameraNode(ReplaySource("."), "cell1", "cam0", publish_hz=-1)
