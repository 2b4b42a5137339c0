"""`fsg bench soak` on small settings (issue 16): the HTTP soak against a real `fsg serve` and the
fault soak with a real router, a real sim executor SIGKILLed mid-job and a router restart; and the
audit that the fault soak's verdict rests on flags a job run twice or ending twice. Speed targets
are the benchmark's (README "Latency"), not asserted here."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from fsg.schemas import JobState, StatusEvent
from fsg_tools.bench import soak_bench

REPO = Path(__file__).resolve().parents[2]


def test_soak_runs_both_phases_and_every_job_ends_once(tmp_path):
    r = soak_bench.run(models_dir=REPO / "models", duration_s=3, clients=2, plans=4, executor_kills=1,
                       router_restarts=1, out=tmp_path, show=False)
    h = r["http"]
    assert h["error_count"] == 0 and h["ok"] > 0 and h["clients"] == 2, h
    assert h["rss_mib"]["samples"] >= 2 and h["rss_mib"]["start"] > 0
    f = r["faults"]
    assert sorted(x["fault"] for x in f["faults"]) == ["kill_executor", "restart_router"], f["faults"]
    assert f["duplicates"]["after_restart"] == 1 and f["duplicates"]["late"] >= 1
    assert not f["violations"] and not f["lost"], f
    assert f["jobs_ending_once"] == 4 and f["jobs_run_twice"] == 0
    # the job the executor was killed in ends once: failed, interrupted (never run again)
    killed = next(x for x in f["faults"] if x["fault"] == "kill_executor")
    assert killed["while"] == "moving" and killed["final"] == "failed" and "interrupted" in killed["final_reason"]
    assert r["targets"]["every_job_ends_once"]["met"] and r["targets"]["none_run_twice"]["met"]
    assert r["targets"]["http_errors"]["met"]
    saved = json.loads((tmp_path / "soak_bench.json").read_text())
    assert saved["faults"]["plans"] == 4 and "machine" in saved
    md = (tmp_path / "soak_bench.md").read_text()
    assert "| plans |" in md and "| clients |" in md and "every_job_ends_once" in md


@pytest.fixture
def event_log():
    import zenoh
    from fsg.zenoh_config import zenoh_config
    from fsg_tools.cell_processes import EventLog

    s = zenoh.open(zenoh_config("peer", [], [], False))
    log = EventLog(s)
    yield log
    log.close()
    s.close()


def ev(seq: int, state: str, job: str = "j1") -> StatusEvent:
    return StatusEvent(job_id=job, seq=seq, state=JobState(state), reason="r" if state == "failed" else None)


def test_the_audit_flags_a_second_run_and_a_second_final(event_log):
    for e in (ev(0, "accepted"), ev(1, "moving"), ev(2, "failed"), ev(3, "accepted"), ev(4, "moving"),
              ev(5, "succeeded")):
        event_log.add(e)
    a = event_log.audit("j1")
    assert a["finals"] == 2 and a["runs"] == 2 and a["motions"] == 2 and a["after_final"] == 3
    event_log.add(ev(1, "closing", "j2"))
    event_log.add(ev(1, "moving", "j2"))
    assert event_log.audit("j2")["conflicts"] == [1]


def test_the_audit_of_a_clean_job_with_a_repeated_event(event_log):
    for e in (ev(0, "accepted"), ev(1, "moving"), ev(2, "failed"), ev(2, "failed")):  # caught up twice
        event_log.add(e)
    a = event_log.audit("j1")
    assert a == {**a, "finals": 1, "runs": 1, "motions": 1, "conflicts": [], "after_final": 0,
                 "final_state": "failed", "final_reason": "r"}


def test_soak_cli_rejects_bad_counts(capsys):
    from fsg.cli import main

    assert main(["bench", "soak", "--plans", "-1", "--clients", "0"]) == 2
    err = capsys.readouterr().err
    assert "--plans: must be >= 0" in err and "--clients: must be >= 1" in err
