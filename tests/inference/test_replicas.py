"""Replicas (issue 18 item 4): two real service processes declare the same grasp queryable; one
answers each query (BEST_MATCHING over complete queryables), a replica that hangs costs the query a
timeout error, one that dies mid-query ends the query with an error within its timeout (not a
hang), and the next query goes to the survivor. Loopback Zenoh peers, multicast scouting off."""

from __future__ import annotations

import os
import signal
import threading
import time

import pytest
from fsg.grasp_query import GraspNoReply, ZenohGraspClient

from .helpers import SHIPPED


@pytest.fixture()
def replicas():
    if not (SHIPPED / "fsg.onnx").exists():
        pytest.skip("no shipped models")
    from fsg_tools.bench.serve_zenoh import Replica

    reps = [Replica(i, SHIPPED, "fsg", 1, 1, 4, "cpu", "fp32") for i in range(2)]
    try:
        for r in reps:
            r.wait_ready()
        yield reps
    finally:
        for r in reps:
            if r.proc.poll() is None:
                os.kill(r.proc.pid, signal.SIGCONT)
            r.close()


def _frame():
    from fsg_tools.bench.serve_zenoh import _frame_bytes, synthetic_frame

    return _frame_bytes(*synthetic_frame(2))


def test_a_dead_replica_costs_its_query_an_error_and_the_next_goes_to_the_other(replicas):
    import zenoh
    from fsg.zenoh_config import zenoh_config

    frame = _frame()
    with zenoh.open(zenoh_config("peer", [r.endpoint for r in replicas], [], False)) as s:
        c = ZenohGraspClient(s, "bench")
        picked = None
        for _ in range(100):  # until the peers have met
            try:
                _, picked = c.grasp_reply(frame=frame, timeout=10)
                break
            except GraspNoReply:
                time.sleep(0.1)
        assert picked in ("r0", "r1")
        for _ in range(3):  # the shared key goes to one replica, the same one each time
            assert c.grasp_reply(frame=frame, timeout=10)[1] == picked
        victim = next(r for r in replicas if r.replica_id == picked)
        survivor = next(r for r in replicas if r is not victim)

        os.kill(victim.proc.pid, signal.SIGSTOP)  # hung: the query waits out its timeout, then fails
        t0 = time.monotonic()
        with pytest.raises(GraspNoReply) as ei:
            c.grasp_reply(frame=frame, timeout=2.0)
        assert ei.value.code == "timeout" and time.monotonic() - t0 < 2.0 + 3.0

        outcome: dict = {}
        asking = threading.Event()

        def ask():  # delivered to the hung replica, which then dies with it
            asking.set()
            t = time.monotonic()
            try:
                outcome["answer"] = c.grasp_reply(frame=frame, timeout=20.0)
            except GraspNoReply as exc:
                outcome["error"] = exc
            outcome["s"] = time.monotonic() - t

        th = threading.Thread(target=ask)
        th.start()
        assert asking.wait(10)
        time.sleep(0.3)
        victim.proc.kill()
        victim.proc.wait(timeout=10)
        th.join(timeout=30)
        assert not th.is_alive(), "the query hung"
        # its session closed: Zenoh ends the query at once ("no_reply"), not at the 20 s timeout
        assert "error" in outcome and outcome["error"].code == "no_reply" and outcome["s"] < 20.0
        # the dead replica's queryable went with its session: the next query is the survivor's
        answer, rid = c.grasp_reply(frame=frame, timeout=20)
        assert rid == survivor.replica_id and answer["grasps"]
