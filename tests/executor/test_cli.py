"""The CLI: commands registered, `fsg status` prints a cell's events, the hand check runs."""

from __future__ import annotations

import subprocess
import sys
import time

from fsg.cli import build_parser

from .helpers import family_spec, place, truth_plan


def test_commands_are_registered():
    p = build_parser()
    a = p.parse_args(["executor", "run", "--adapter", "ur-rtde", "--ur-host", "10.0.0.5", "--connect",
                      "tcp/10.0.0.2:7447", "--mode", "client", "--executor-id", "arm2"])
    from fsg_executor.cli import build_config
    cfg = build_config(a)
    assert cfg.adapter == "ur-rtde" and cfg.ur.host == "10.0.0.5" and cfg.zenoh.mode == "client"
    assert cfg.zenoh.connect == ["tcp/10.0.0.2:7447"] and cfg.executor_id == "arm2"
    zc = cfg.zenoh.to_zenoh_config()
    assert '"client"' in zc.get_json("mode")
    assert p.parse_args(["status", "--follow"]).follow


def test_status_follow_prints_the_events_of_the_cell(cell):
    # --job: the command exits at the job's final event; the timeout only bounds a job that never ends
    cmd = [sys.executable, "-m", "fsg.cli", "status", "--connect", cell.endpoint, "--timeout", "90",
           "--job", "printed-job"]
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    try:
        t_end = time.monotonic() + 60  # the subscriber process starts, connects and says so
        head = []
        while time.monotonic() < t_end:
            ln = proc.stdout.readline()
            head.append(ln)
            if not ln or ln.startswith("listening on "):
                break
        assert head and head[-1].startswith("listening on "), "".join(head)
        time.sleep(0.5)  # the subscription reaches the executor's peer
        spec = family_spec("box")
        body = place(cell.world, spec)
        cell.client.execute(truth_plan(cell.world, body, spec, job_id="printed-job"), timeout=60)
        out, _ = proc.communicate(timeout=100)
    finally:
        if proc.poll() is None:
            proc.kill()
    lines = [ln for ln in out.splitlines() if "printed-job" in ln and not ln.startswith("listening on ")]
    assert any("succeeded" in ln for ln in lines), out
    assert any("closing primitive=normal" in ln for ln in lines), out


def test_hand_check_reports_rates_per_class():
    from fsg_tools.handcheck import format_table, run_hand_check
    res = run_hand_check(trials=1, classes=("flat", "opaque"), arm="floating", progress=False)
    assert set(res) == {"flat", "opaque"} and all(r.trials == 1 for r in res.values())
    table = format_table(res, 1, "floating", "test", 1.0)
    assert "| flat |" in table and "| opaque |" in table
    recs = [t for r in res.values() for t in r.records]
    assert len(recs) == 2 and all(t.family and t.primitive in (0, 1, 2) for t in recs)
    from fsg_tools.handcheck import format_by_family
    fam = format_by_family(res)
    assert all(f"| {t.family} |" in fam for t in recs)
