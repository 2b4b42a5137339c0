"""The replay driver end to end through the service: scenes of `fsg data generate` exported to
the replay layout, served by the camera node over Zenoh (loopback peers), captured as the cell
software does (ExecutorClient.capture) and posted to the real inference app (shipped models,
uvicorn on a free loopback port)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

REPO = Path(__file__).resolve().parents[2]


def test_replayed_frames_get_grasps_from_the_service(generated_data, tmp_path):
    if not (REPO / "models" / "fsg.onnx").exists():
        pytest.skip("no shipped models")
    from fsg.camera.node import CameraNode
    from fsg.camera.replay import ReplaySource, export_dataset
    from fsg.geometry import PinholeCamera, TablePlane
    from fsg.grasp_client import GraspClient
    from fsg.sim.dataset_reader import load_dataset
    from fsg_executor.client import ExecutorClient
    from fsg_inference.app import create_app
    from fsg_inference.server_thread import ServerThread
    from fsg_inference.settings import Settings

    from .helpers import endpoint, node_conf

    rep = tmp_path / "rep"
    export_dataset(generated_data, rep, limit=1, fps=5)
    scene = load_dataset(generated_data)[0]
    ep = endpoint()
    srv = ServerThread(create_app(Settings(models_dir=REPO / "models", intra_op_threads=1, warmup_runs=1,
                                           execute_enabled=False, log_level="WARNING"))).start(wait_ready=True, timeout=120)
    try:
        with CameraNode(ReplaySource(rep), "cell1", "cam0", node_conf(ep)) as node:
            assert node.wait_streaming(10.0)
            with ExecutorClient(cell="cell1", connect=[ep]) as c:
                frame = c.capture("cam0", timeout=10.0)
        cam = PinholeCamera(frame.intrinsics, frame.T_world_camera)
        with GraspClient(srv.url) as gc:
            answer = gc.grasp(frame.rgb, frame.depth_m(), cam, TablePlane.from_coefficients(frame.table_plane),
                              model="fsg", top_k=3)
    finally:
        srv.stop()
    assert np.array_equal(frame.rgb, scene["rgb"])
    assert len(answer["grasps"]) >= 1 and answer["grasps"][0]["world"] is not None
    g = answer["grasps"][0]["world"]
    assert abs(g["x"]) < 0.3 and abs(g["y"]) < 0.3  # on the table under the camera
