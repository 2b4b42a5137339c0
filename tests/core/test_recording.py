"""fsg.recording: an MCAP recording written and read back by the project's reader (frames, answers
with their grasps, plans, status events, executor states, in log-time order with their stamps)."""

from __future__ import annotations

import json

import numpy as np
import pytest
from fsg.frames import RGBDFrame
from fsg.geometry import CameraIntrinsics
from fsg.schemas import ExecutorState, FrameInfo, GraspPlan, PlanGrasp, PlanHeights, StatusEvent

pytest.importorskip("mcap")
from fsg.recording import TOPICS, Recorder, read_recording  # noqa: E402

T = np.array([[1, 0, 0, 0], [0, -1, 0, 0], [0, 0, -1, 1.0], [0, 0, 0, 1]], float)


def _frame(i: int) -> RGBDFrame:
    rng = np.random.default_rng(i)
    rgb = rng.integers(0, 255, (48, 64, 3), dtype=np.uint8)
    depth = (0.9 + 0.1 * rng.random((48, 64))).astype(np.float32)
    depth[0, :5] = 0.0
    return RGBDFrame(rgb, depth, CameraIntrinsics(60.0, 61.0, 32.0, 24.0, 64, 48, 0.001), T,
                     (0.0, 0.0, -1.0, 1.0), 1_700_000_000_000_000_000 + i, "cam0")


def _answer(job: str) -> dict:
    g = {"rank": 1, "quality": 0.9, "pixel": {"x": 30.0, "y": 20.0, "angle_rad": 0.3, "width_px": 12.0},
         "height": {"predicted_m": 0.05, "measured_m": 0.048, "sigma_m": None},
         "primitive": {"id": 2, "name": "normal", "close_height_m": 0.03, "reason": None}, "world": None}
    return {"schema_version": 1, "request_id": "r1", "model": {"name": "fsg", "version": "1", "sha256": "x"},
            "table_depth_m": 1.0, "grasps": [g, {**g, "rank": 2, "quality": 0.5}], "job_id": job,
            "timings_ms": {"decode": 1, "preprocess": 1, "inference": 1, "postprocess": 1, "total": 4},
            "overlay_png_base64": "AAAA"}


def test_a_recording_reads_back_whole_and_in_order(tmp_path):
    path = tmp_path / "run.mcap"
    frames = [_frame(0), _frame(1)]
    plan = GraspPlan(job_id="job1", grasp=PlanGrasp(x=0.1, y=0.0, z=0.05, yaw_rad=0.3, width_m=0.04),
                     heights=PlanHeights(predicted_m=0.05), frame=FrameInfo())
    with Recorder(path) as rec:
        seq0 = rec.frame(frames[0])
        rec.answer(_answer("job1"), seq0)
        rec.plan(plan)
        for s, st in enumerate(["accepted", "moving", "succeeded"]):
            rec.status(StatusEvent(job_id="job1", seq=s, state=st, stamp=1000.0 + s))
        rec.executor_state(ExecutorState(executor_id="ex", adapter="sim", state="idle"))
        assert rec.frame(frames[1]) == seq0 + 1
    r = read_recording(path)
    assert [e.log_ns for e in r.entries] == sorted(e.log_ns for e in r.entries)
    order = [e.topic for e in r.entries if e.topic in ("/camera/info", "/grasp/answer", "/cell/plans", "/cell/status")]
    assert order == ["/camera/info", "/grasp/answer", "/cell/plans", "/cell/status", "/cell/status",
                     "/cell/status", "/camera/info"]
    back = r.frames()
    assert len(back) == 2
    for a, b in zip(frames, back):
        assert np.array_equal(a.rgb, b.rgb)
        assert np.abs(a.depth_m() - b.depth_m()).max() <= 0.5e-4 + 1e-7  # 0.1 mm steps
        assert b.camera_id == "cam0" and b.stamp_ns == a.stamp_ns and np.allclose(b.T_world_camera, T)
        assert b.table_plane == a.table_plane and b.intrinsics.fx == 60.0
    ans = r.topic("/grasp/answer")[0]
    assert ans["frame_seq"] == seq0 and [g["rank"] for g in ans["grasps"]] == [1, 2]
    assert "overlay_png_base64" not in ans
    ann = r.topic("/grasp/annotations")[0]
    assert len(ann["points"]) == 2 and len(ann["points"][0]["points"]) == 4
    assert [e["state"] for e in r.topic("/cell/status")] == ["accepted", "moving", "succeeded"]
    st = [e for e in r.entries if e.topic == "/cell/status"]
    assert [e.publish_ns for e in st] == [int((1000.0 + s) * 1e9) for s in range(3)]
    assert r.topic("/cell/plans")[0]["job_id"] == "job1"
    assert r.topic("/cell/executor")[0]["state"] == "idle"


def test_the_channels_carry_foxglove_and_fsg_schemas(tmp_path):
    from mcap.reader import make_reader

    path = tmp_path / "run.mcap"
    with Recorder(path) as rec:
        rec.frame(_frame(0))
    with open(path, "rb") as fh:
        summary = make_reader(fh).get_summary()
    by_topic = {c.topic: summary.schemas[c.schema_id] for c in summary.channels.values()}
    assert {t: s.name for t, s in by_topic.items()} == TOPICS
    assert all(s.encoding == "jsonschema" and json.loads(s.data) for s in by_topic.values())
    assert all(c.message_encoding == "json" for c in summary.channels.values())


def test_another_mcap_file_is_refused(tmp_path):
    from mcap.writer import Writer

    path = tmp_path / "other.mcap"
    with open(path, "wb") as fh:
        w = Writer(fh)
        w.start(profile="ros2", library="x")
        w.finish()
    with pytest.raises(ValueError, match="not an fsg recording"):
        read_recording(path)
