"""The worker as a real process (`fsg executor run`): SIGKILL mid-job and restart, SIGTERM."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time

import pytest
from fsg.schemas import FrameInfo, GraspPlan, JobState, PlanGrasp, PlanHeights

from .helpers import free_port


def _start(port: int, journal, executor_id="proc1"):
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    cmd = [sys.executable, "-m", "fsg.cli", "executor", "run", "--adapter", "sim", "--cell", "cell1",
           "--executor-id", executor_id, "--listen", f"tcp/127.0.0.1:{port}", "--journal", str(journal),
           "--sensor", "ideal"]
    return subprocess.Popen(cmd, env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)


def _plan_for(obj: dict, job_id: str) -> GraspPlan:
    x, y, z = obj["position"]
    return GraspPlan(job_id=job_id, grasp=PlanGrasp(x=x, y=y, z=0.05, yaw_rad=0.0, width_m=0.06),
                     heights=PlanHeights(predicted_m=0.05, measured_m=0.05), frame=FrameInfo())


@pytest.fixture
def client():
    from fsg_executor.client import ExecutorClient
    port = free_port()
    c = ExecutorClient("cell1", connect=[f"tcp/127.0.0.1:{port}"])
    c.port = port
    yield c
    c.close()


def _stop(proc):
    if proc.poll() is None:
        proc.kill()
    proc.wait(10)


def test_sigkill_mid_job_then_restart_fails_the_job_interrupted_never_reexecuted(client, tmp_path):
    journal = tmp_path / "journal.sqlite"
    proc = _start(client.port, journal)
    try:
        client.wait_for_executor("proc1", timeout=60)
        objs = client.reset_scene("proc1", ["box"], seed=1)
        plan = _plan_for(objs[0], "killed-job")
        f = client.follow(plan.job_id)
        time.sleep(0.05)
        client.publish_plan(plan)
        assert f.wait_for(lambda e: e.state == JobState.MOVING, 30) is not None
        proc.send_signal(signal.SIGKILL)
        proc.wait(10)
        assert f.final is None  # died without a final state

        proc = _start(client.port, journal)
        client.wait_for_executor("proc1", timeout=60)
        final = f.wait_final(20)  # published at restart, or caught up from the status queryable
        assert final.state == JobState.FAILED and "interrupted" in final.reason
        # Delivered again after the restart: ignored, never executed.
        client.publish_plan(plan)
        time.sleep(1.0)
        f.poll()
        ev = f.events
        assert sum(e.final for e in ev) == 1
        assert [e.seq for e in ev] == sorted({e.seq for e in ev})
        assert client.last_status(plan.job_id).state == JobState.FAILED
        st = client.state("proc1")[0]
        assert st.state == "idle" and st.current_job is None
        f.close()
    finally:
        _stop(proc)


def test_sigterm_closes_cleanly_and_withdraws_liveliness(client, tmp_path):
    proc = _start(client.port, tmp_path / "j.sqlite", executor_id="term1")
    try:
        client.wait_for_executor("term1", timeout=60)
        proc.send_signal(signal.SIGTERM)
        rc = proc.wait(30)
        out = proc.stdout.read()
        assert rc == 0, out
        assert "stopped" in out
        t_end = time.monotonic() + 10
        while time.monotonic() < t_end and "term1" in client.executors(timeout=0.5):
            time.sleep(0.1)
        assert "term1" not in client.executors(timeout=0.5)
    finally:
        _stop(proc)


def test_sigterm_during_a_job_aborts_it_safely(client, tmp_path):
    proc = _start(client.port, tmp_path / "j2.sqlite", executor_id="term2")
    try:
        client.wait_for_executor("term2", timeout=60)
        objs = client.reset_scene("term2", ["box"], seed=2)
        plan = _plan_for(objs[0], "aborted-job")
        f = client.follow(plan.job_id)
        time.sleep(0.05)
        client.publish_plan(plan)
        assert f.wait_for(lambda e: e.state == JobState.MOVING, 30) is not None
        proc.send_signal(signal.SIGTERM)
        final = f.wait_final(30)
        assert final.state == JobState.FAILED and "shutting down" in final.reason
        assert proc.wait(30) == 0
        f.close()
    finally:
        _stop(proc)
