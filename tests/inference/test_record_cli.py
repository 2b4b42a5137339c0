"""`fsg record` as a real process against a fake cell on a real loopback Zenoh peer (ui_cell.py):
the frames, plans and status events put while it runs are in the file, read back in order; bad
options exit 2 naming them."""

from __future__ import annotations

import signal
import subprocess
import sys
import time

import pytest
from fsg.net import free_port
from fsg.schemas import FrameInfo, GraspPlan, PlanGrasp, PlanHeights, StatusEvent, dumps

from .ui_cell import CELL, fake_cell

pytest.importorskip("mcap")


def test_fsg_record_writes_frames_plans_and_events(tmp_path):
    from fsg import keys
    from fsg.recording import read_recording

    out = tmp_path / "cell.mcap"
    port = free_port()
    with fake_cell(port) as cell:
        p = subprocess.Popen([sys.executable, "-m", "fsg.cli", "record", "--out", str(out), "--cell", CELL,
                              "--connect", f"tcp/127.0.0.1:{port}", "--frame-period", "0.5"],
                             stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        try:
            first = p.stdout.readline()  # printed once its subscribers are declared (however slow the start)
            assert first.startswith("recording cell"), first + p.stderr.read()
            t_end = time.time() + 4.0
            i = 0
            while time.time() < t_end:  # keep putting: the recorder's subscriptions link in their own time
                job = f"job{i}"
                plan = GraspPlan(job_id=job, cell=CELL, grasp=PlanGrasp(x=0.1, y=0.0, z=0.05, yaw_rad=0.0, width_m=0.04),
                                 heights=PlanHeights(predicted_m=0.05), frame=FrameInfo())
                cell.session.put(keys.plans(CELL), dumps(plan))
                for s, st in enumerate(["accepted", "moving", "succeeded"]):
                    cell.put_status(StatusEvent(job_id=job, seq=s, state=st, executor_id="ex0"))
                    time.sleep(0.05)
                i += 1
                time.sleep(0.2)
            time.sleep(0.5)
            p.send_signal(signal.SIGTERM)  # as Ctrl-C: the file is finished and closed
            stdout, stderr = p.communicate(timeout=30)
        finally:
            if p.poll() is None:
                p.kill()
    assert p.returncode == 0, stdout + stderr
    assert "recorded" in stdout and str(out) in stdout
    r = read_recording(out)
    assert len(r.frames()) >= 3 and r.frames()[0].rgb.shape == (480, 640, 3)
    assert r.topic("/cell/executor")[0]["executor_id"] == "ex0"
    plans = [m["job_id"] for m in r.topic("/cell/plans")]
    status = r.topic("/cell/status")
    assert len(plans) >= 3 and status
    for job in plans[1:-1]:  # jobs fully inside the recording: their three events in order
        assert [e["state"] for e in status if e["job_id"] == job] == ["accepted", "moving", "succeeded"]
    for job in plans[1:-1]:
        assert [e["seq"] for e in status if e["job_id"] == job] == [0, 1, 2]  # in log-time order

def test_fsg_record_bad_options_exit_2(tmp_path):
    r = subprocess.run([sys.executable, "-m", "fsg.cli", "record", "--out", str(tmp_path / "x.mcap"),
                        "--cell", "a/b", "--duration", "1"], capture_output=True, text=True, timeout=60)
    assert r.returncode == 2 and "--cell" in r.stderr
    r = subprocess.run([sys.executable, "-m", "fsg.cli", "record", "--out", str(tmp_path / "no" / "dir" / "x.mcap"),
                        "--frame-period", "-1"], capture_output=True, text=True, timeout=60)
    assert r.returncode == 2 and "--frame-period" in r.stderr
