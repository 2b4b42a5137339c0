"""The shipped router configuration (deploy/zenoh/router.json5: user/password authentication and
access control) run as an in-process router on loopback with real Zenoh clients (issue 16): an
unauthenticated or wrongly authenticated client cannot connect, so its plans and stops never reach
the executor; the service's and the cell software's credentials may put plans and control; only
the executor's may put status; everyone authenticated follows the jobs."""

from __future__ import annotations

import json
import queue
import time
import uuid
from pathlib import Path

import pytest
from fsg import keys
from fsg.net import free_port
from fsg.schemas import FrameInfo, GraspPlan, PlanGrasp, PlanHeights
from fsg.zenoh_config import ZenohConfigError, zenoh_config

from .fake_adapter import FakeAdapter

zenoh = pytest.importorskip("zenoh")
ROUTER = Path(__file__).resolve().parents[2] / "deploy" / "zenoh" / "router.json5"


def plan() -> GraspPlan:
    return GraspPlan(job_id=uuid.uuid4().hex, grasp=PlanGrasp(x=0.02, y=-0.03, z=0.05, yaw_rad=0.3, width_m=0.06),
                     heights=PlanHeights(predicted_m=0.05, measured_m=0.05), frame=FrameInfo())


@pytest.fixture(scope="module")
def acl_cell(tmp_path_factory):
    from fsg_executor.client import ExecutorClient
    from fsg_executor.config import ExecutorConfig, ZenohSettings
    from fsg_executor.grasp_sequence import MotionConfig
    from fsg_executor.worker import Worker
    from fsg_tools.security import init

    tmp = tmp_path_factory.mktemp("acl")
    files = init(tmp / "secrets")  # the credentials and configs the deployment uses (README "Security")
    users = dict(line.split(":", 1) for line in files["zenoh_credentials"].read_text().split())
    assert set(users) == {"inference", "executor", "cell"}
    ep = f"tcp/127.0.0.1:{free_port()}"
    text = files["router"].read_text().replace("/run/secrets/zenoh_credentials", str(files["zenoh_credentials"]))
    (tmp / "router.json5").write_text(text.replace("tcp/0.0.0.0:7447", ep))
    router = zenoh.open(zenoh_config("router", None, None, False, tmp / "router.json5"))

    def creds(user, password=None):
        if password is None and user in users:
            return files[f"zenoh_{user}"]
        f = tmp / f"{user}-{password}.json5"
        f.write_text(json.dumps({"transport": {"auth": {"usrpwd": {"user": user, "password": password}}}}))
        return f

    def client(user=None, password=None):
        return zenoh.open(zenoh_config("client", [ep], None, False, creds(user, password) if user else None))

    adapter = FakeAdapter()
    cfg = ExecutorConfig(executor_id="acl1", journal_path=tmp / "journal.sqlite", motion=MotionConfig(hold_s=0.0),
                         zenoh=ZenohSettings(mode="client", connect=[ep], config=creds("executor")))
    worker = Worker(cfg, adapter).start()
    cell = ExecutorClient("cell1", session=client("cell"))
    cell.wait_for_executor("acl1", timeout=15)  # liveliness and the state queryable pass the ACL
    yield {"client": client, "worker": worker, "cell": cell, "adapter": adapter}
    cell.close()
    worker.stop()
    router.close()


@pytest.mark.parametrize("user,password", [(None, None), ("cell", "wrong"), ("intruder", "x")])
def test_no_or_wrong_credentials_cannot_connect(acl_cell, user, password):
    with pytest.raises(Exception, match="Unable to connect"):
        acl_cell["client"](user, password)


def test_the_services_credentials_put_a_plan_that_runs(acl_cell):
    from fsg_executor.client import ExecutorClient

    svc = ExecutorClient("cell1", session=acl_cell["client"]("inference"))
    try:
        events = svc.execute(plan(), timeout=30)
        assert events[-1].state.value == "succeeded", [(e.state.value, e.reason) for e in events]
        assert acl_cell["cell"].state("acl1")[0].state == "idle"  # the cell software may query the state
    finally:
        svc.close()


def test_the_cell_softwares_credentials_may_stop_but_not_put_status(acl_cell):
    cell = acl_cell["cell"]
    got: queue.Queue = queue.Queue()
    sub = cell.session.declare_subscriber(keys.status_all("cell1"), lambda s: got.put(bytes(s.payload.to_bytes())))
    forged = acl_cell["client"]("cell")
    try:
        time.sleep(0.5)
        forged.put(keys.status("cell1", "forged"), b'{"state": "succeeded"}')
        with pytest.raises(queue.Empty):
            got.get(timeout=1.5)  # the router drops the cell software's status put
        p = plan()
        events = cell.execute(p, timeout=30)  # the cell software may put plans; its status reaches it
        assert events[-1].state.value == "succeeded"
        before = len(acl_cell["worker"].executed)
        cell.stop("acl test")  # control from the cell software is accepted (nothing runs: no effect)
        assert len(acl_cell["worker"].executed) == before
    finally:
        sub.undeclare()
        forged.close()


def test_the_executors_credentials_do_not_put_plans(acl_cell):
    ex = acl_cell["client"]("executor")
    try:
        before = len(acl_cell["worker"].executed)
        p = plan()
        ex.put(keys.plans("cell1"), p.model_dump_json().encode())
        time.sleep(1.5)
        assert len(acl_cell["worker"].executed) == before
        assert acl_cell["cell"].last_status(p.job_id) is None  # never journalled
    finally:
        ex.close()


def test_a_bad_config_file_is_named(tmp_path):
    bad = tmp_path / "bad.json5"
    bad.write_text("{ mode: ")
    with pytest.raises(ZenohConfigError, match="bad.json5"):
        zenoh_config("client", config_file=bad)


def test_security_init_writes_owner_only_files_and_refuses_to_overwrite(tmp_path):
    from fsg_inference.auth import Auth
    from fsg_inference.settings import Settings
    from fsg_tools.security import init, main

    files = init(tmp_path, cell="cell2")
    assert all(f.stat().st_mode & 0o077 == 0 for f in files.values())
    assert '"fsg/cell2/plans"' in files["router"].read_text() and "fsg/cell1/" not in files["router"].read_text()
    plain = dict(line.split() for line in files["api_keys_txt"].read_text().splitlines())
    auth = Auth(Settings(api_keys_file=files["api_keys"]))
    assert auth.principal({b"x-api-key": plain["operator"].encode()}).scopes == {"read", "execute"}
    assert plain["operator"] not in files["api_keys"].read_text()  # hashed at rest
    env = dict(line.split("=", 1) for line in files["env"].read_text().splitlines())
    assert env["FSG_DEMO_API_KEY"] == plain["operator"]
    assert Auth(Settings(api_keys=env["FSG_API_KEYS"].strip("'"))).principal(
        {b"x-api-key": plain["viewer"].encode()}).scopes == {"read"}
    assert main(["init", str(tmp_path)]) == 1  # exists: not replaced without --force


def _grasp_queryable(session, replica: str):
    """A queryable on the grasp keys as the service declares them (fsg_inference.zenoh_grasp)."""
    def reply(key):
        return lambda q: (q.reply(key, b'{"grasps": []}', encoding="application/json",
                                  attachment=json.dumps({"replica": replica}).encode()), q.drop())
    return [session.declare_queryable(k, reply(k), complete=True)
            for k in (keys.grasp("cell1"), keys.inference_grasp("cell1", replica))]


def test_the_cell_software_asks_the_services_grasp_queryable_and_only_the_service_serves_it(acl_cell):
    from fsg.grasp_query import GraspNoReply, ZenohGraspClient

    asker = ZenohGraspClient(acl_cell["cell"].session, "cell1")
    ex = acl_cell["client"]("executor")
    fake = _grasp_queryable(ex, "ex")  # the executor's credentials may not serve grasps: the router drops it
    try:
        time.sleep(0.5)
        with pytest.raises(GraspNoReply):
            asker.grasp("cam0", timeout=1.5)
        svc = acl_cell["client"]("inference")
        ents = _grasp_queryable(svc, "r1")
        try:
            answer, rid = None, None
            for _ in range(50):  # until the declaration has reached the router
                try:
                    answer, rid = asker.grasp_reply("cam0", timeout=2.0)
                    break
                except GraspNoReply:
                    time.sleep(0.1)
            assert rid == "r1" and answer == {"grasps": []}
            assert asker.grasp_reply("cam0", replica="r1", timeout=5.0)[1] == "r1"  # its own key too
            # the executor's credentials may not ask for grasps (nor, so, execute through the service)
            ex2 = acl_cell["client"]("executor")  # a session without a queryable of its own
            try:
                with pytest.raises(GraspNoReply):
                    ZenohGraspClient(ex2, "cell1").grasp("cam0", timeout=1.5)
            finally:
                ex2.close()
        finally:
            for e in ents:
                e.undeclare()
            svc.close()
    finally:
        for e in fake:
            e.undeclare()
        ex.close()
