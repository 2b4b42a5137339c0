"""`fsg bench grasp --record DIR` (issue 17): a 1-trial closed-loop run on the shipped FSG model
(real service, real executor over Zenoh, PyBullet) writes the trial as a recording that
fsg.recording reads back: the frame, the answer, the plan, the job's status events in order, the
executor's state, and the trial's outcome."""

import json
from pathlib import Path

import pytest
from fsg.recording import read_recording
from fsg_tools.bench import grasp_bench

REPO = Path(__file__).resolve().parents[2]


def test_a_recorded_trial_reads_back_in_order(tmp_path):
    if not (REPO / "models" / "fsg.onnx").exists():
        pytest.skip("no shipped models")
    data = grasp_bench.run(["fsg"], trials_per_object=1, seed=3, objects=["box"], max_trials=1,
                           out_dir=str(tmp_path / "out"), json_path=str(tmp_path / "g.json"),
                           models_dir=str(REPO / "models"), record_dir=str(tmp_path / "rec"))
    (trial,) = data["records"]["FSG"]
    (entry,) = json.loads((tmp_path / "rec" / "index.json").read_text())["trials"]
    assert entry["file"] == f"fsg/trial000-{trial['object'].replace('/', '_')}.mcap"  # shape ids hold '/'
    assert (entry["object"], entry["success"], entry["reason"]) == (trial["object"], trial["success"], trial["reason"])
    r = read_recording(tmp_path / "rec" / entry["file"])
    meta = r.metadata["trial"]
    assert meta["object"] == trial["object"] and json.loads(meta["success"]) is trial["success"]
    from fsg.sim.objects import object_library
    from fsg_tools.bench.trials import make_trials

    (t,) = make_trials(object_library("test"), 1, 3, ["box"])[:1]
    assert meta["final_state"] == trial["final_state"] and json.loads(meta["seed"]) == list(t.seed)
    (frame,) = r.frames()
    assert frame.rgb.shape == (480, 640, 3) and frame.T_world_camera is not None and frame.table_plane is not None
    (answer,) = r.topic("/grasp/answer")
    assert answer["frame_seq"] == 1 and answer["grasps"][0]["pixel"] == trial["pixel"]
    (plan,) = r.topic("/cell/plans")
    assert plan["request_id"] == answer["request_id"] and plan["source"] == "fsg"
    events = r.topic("/cell/status")
    assert [e["job_id"] for e in events] == [plan["job_id"]] * len(events)
    assert [e["seq"] for e in events] == list(range(len(events)))
    assert events[-1]["state"] == trial["final_state"] and events[0]["state"] == "accepted"
    assert r.topic("/cell/executor")[-1]["last_job"] == plan["job_id"]
    order = [e.topic for e in r.entries if e.topic in ("/camera/info", "/grasp/answer", "/cell/plans", "/cell/status")]
    assert order[:3] == ["/camera/info", "/grasp/answer", "/cell/plans"] and set(order[3:]) == {"/cell/status"}


def test_record_is_refused_for_clutter_rounds(tmp_path, capsys):
    from fsg.cli import main

    assert main(["bench", "grasp", "--clutter", "3", "--record", str(tmp_path / "rec")]) == 2
    assert "--record" in capsys.readouterr().err and not (tmp_path / "rec").exists()
