"""JobFollower.wait_final against status events published by a real Zenoh peer (loopback, free
port, no router): a slow job that keeps reporting is waited for with idle=True, a silent one is not."""

from __future__ import annotations

import contextlib
import threading
import time
import uuid

import pytest
from fsg import keys
from fsg.net import free_port
from fsg.schemas import JobState, StatusEvent
from fsg_executor.client import ExecutorClient


@pytest.fixture
def pair():
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    pub = ExecutorClient("cellT", listen=[endpoint])
    sub = ExecutorClient("cellT", connect=[endpoint])
    time.sleep(0.3)
    yield pub, sub
    sub.close()
    pub.close()


def _report(pub, job_id, states, period_s):
    def run():
        for seq, st in enumerate(states):
            time.sleep(period_s)
            ev = StatusEvent(job_id=job_id, seq=seq, state=st)
            pub.session.put(keys.status("cellT", job_id), ev.model_dump_json().encode())
    t = threading.Thread(target=run, daemon=True)
    t.start()
    return t


SLOW = [JobState.ACCEPTED, JobState.MOVING, JobState.APPROACHING, JobState.CLOSING, JobState.LIFTING,
        JobState.PLACING, JobState.SUCCEEDED]  # 7 events, 0.3 s apart: 2.1 s in all


@contextlib.contextmanager
def following(sub, job_id):
    """A JobFollower of `job_id`, its subscription given time to propagate, closed on exit."""
    f = sub.follow(job_id)
    try:
        time.sleep(0.2)
        yield f
    finally:
        f.close()


def test_idle_wait_follows_a_slow_job_that_keeps_reporting(pair):
    pub, sub = pair
    job = uuid.uuid4().hex
    with following(sub, job) as f:
        _report(pub, job, SLOW, 0.3)
        assert f.wait_final(1.0, idle=True).state == JobState.SUCCEEDED  # 2.1 s > 1 s in all


def test_total_wait_gives_up_on_the_same_slow_job(pair):
    pub, sub = pair
    job = uuid.uuid4().hex
    with following(sub, job) as f:
        t = _report(pub, job, SLOW, 0.3)
        with pytest.raises(TimeoutError, match="no final status within 1 s"):
            f.wait_final(1.0)
        t.join()


def test_idle_wait_gives_up_when_the_job_falls_silent(pair):
    pub, sub = pair
    job = uuid.uuid4().hex
    with following(sub, job) as f:
        _report(pub, job, SLOW[:2], 0.1).join()
        t0 = time.monotonic()
        with pytest.raises(TimeoutError, match="no new status within 1 s"):
            f.wait_final(1.0, idle=True)
        assert time.monotonic() - t0 < 3.5  # one window with the events, one without
