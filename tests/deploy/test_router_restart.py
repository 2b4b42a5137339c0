"""The Zenoh router killed (SIGKILL) and started again mid-run (issue 16): the router, the executor
(`fsg executor run`, PyBullet sim) and the service (`fsg serve`, the shipped model) as real
processes on loopback, both services clients of the router as in docker-compose.yml, multicast
scouting off. While the router is gone the service is not ready; once it is back on the same
endpoint the service is ready again, the executor's liveliness token is seen again (by a client of
the new router and by the service), and plans put after the return, by cell software and through
POST /grasp?execute=true, each execute once with one final event."""

from __future__ import annotations

import time
from pathlib import Path

import httpx
import pytest
from fsg.schemas import FrameInfo, GraspPlan, PlanGrasp, PlanHeights
from fsg_tools.cell_processes import EventLog, ExecutorProcess, RouterProcess, ServiceProcess

REPO = Path(__file__).resolve().parents[2]


def wait_for(cond, timeout: float, what: str):
    t_end = time.monotonic() + timeout
    while time.monotonic() < t_end:
        v = cond()
        if v:
            return v
        time.sleep(0.1)
    raise AssertionError(f"{what}: not within {timeout:.0f} s")


def readyz(svc) -> tuple[int, dict]:
    try:
        r = httpx.get(svc.url + "/readyz", timeout=5)
        return r.status_code, r.json()
    except httpx.HTTPError:
        return 0, {}


def plan_at(obj: dict, job_id: str) -> GraspPlan:
    x, y, _ = obj["position"]
    return GraspPlan(job_id=job_id, grasp=PlanGrasp(x=x, y=y, z=0.05, yaw_rad=0.0, width_m=0.06),
                     heights=PlanHeights(predicted_m=0.05, measured_m=0.05), frame=FrameInfo())


@pytest.fixture
def cell(tmp_path):
    from fsg_executor.client import ExecutorClient

    router = RouterProcess(log=tmp_path / "router.log").start()
    router.wait_listening()
    ex = ExecutorProcess(router.endpoint, tmp_path / "journal.sqlite", hold_s=0.2, log=tmp_path / "executor.log")
    svc = ServiceProcess(REPO / "models", router.endpoint, log=tmp_path / "service.log",
                         extra_env={"FSG_INTRA_OP_THREADS": "1", "FSG_WARMUP_RUNS": "1"})
    ex.start()
    svc.start()
    client = ExecutorClient("cell1", connect=[router.endpoint], mode="client")
    try:
        client.wait_for_executor("exec1", timeout=120)
        svc.wait_ready(120)
        yield {"router": router, "ex": ex, "svc": svc, "client": client, "tmp": tmp_path}
    finally:
        client.close()
        svc.stop()
        ex.stop()
        router.stop()


def logs(cell) -> str:
    return "\n".join(f"--- {n}\n{(cell['tmp'] / n).read_text()[-3000:]}"
                     for n in ("router.log", "executor.log", "service.log") if (cell["tmp"] / n).exists())


def test_router_killed_and_restarted_mid_run(cell):
    from fsg.geometry import PinholeCamera, TablePlane
    from fsg.grasp_client import GraspClient

    router, ex, svc, client = cell["router"], cell["ex"], cell["svc"], cell["client"]
    code, body = readyz(svc)
    assert code == 200 and body["zenoh"]["connected"] and body["zenoh"]["executors_alive"] == 1, body

    router.kill()  # mid-run: every part is connected and idle
    code, body = wait_for(lambda: (r := readyz(svc))[0] == 503 and r, 30, "the service not ready without router")
    assert body["ready"] is False and body["zenoh"]["connected"] is False, body
    assert ex.alive and svc.alive  # neither part died with the router

    router.start()
    router.wait_listening()
    wait_for(lambda: readyz(svc)[0] == 200, 60, "the service ready again")
    # the executor's liveliness token, declared before the fault, reaches the new router
    assert client.wait_for_executor("exec1", timeout=60) == "exec1"
    wait_for(lambda: readyz(svc)[1].get("zenoh", {}).get("executors_alive") == 1, 60,
             "the service sees the executor alive again")

    log = EventLog(client.session)
    try:
        time.sleep(0.3)  # the subscription reaches the router
        # cell software's plan, put after the return
        objs = client.reset_scene("exec1", ["box"], seed=1)
        plan = plan_at(objs[0], "after-router-return")
        client.publish_plan(plan)
        final = log.wait_final(plan.job_id, 90)
        assert final is not None and final.state.value == "succeeded", (log.of(plan.job_id), logs(cell))

        # the service's plan (its publisher reopened its routes through the new router)
        client.reset_scene("exec1", ["box"], seed=2)
        frame = client.capture("sim0")
        cam = PinholeCamera(frame.intrinsics, frame.T_world_camera)
        plane = TablePlane.from_coefficients(frame.table_plane) if frame.table_plane else None
        with GraspClient(svc.url, timeout=60) as http:
            ans = http.grasp(frame.rgb, frame.depth_m(), cam, plane, top_k=1, execute=True)
        job = ans["job_id"]
        assert job, ans
        assert log.wait_final(job, 90) is not None, (log.of(job), logs(cell))

        time.sleep(1.5)  # anything late (a second run, a second final) would arrive by now
        for j in (plan.job_id, job):
            a = log.audit(j)
            assert a["finals"] == 1 and a["runs"] == 1 and a["motions"] == 1, (j, a)
            assert not a["conflicts"] and a["after_final"] == 0, (j, a)
        assert client.last_status(plan.job_id).state.value == "succeeded"  # the journal agrees
    finally:
        log.close()
