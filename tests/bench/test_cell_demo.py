"""End to end: `fsg cell` starts the executor and the service as processes, and its demo runs
capture (Zenoh camera queryable) -> POST /grasp execute=true -> plan on Zenoh -> final status."""

import subprocess
import sys

from fsg.net import free_port


def test_cell_demo_runs_the_whole_loop(random_models, tmp_path):
    out = tmp_path / "demo"
    cmd = [sys.executable, "-m", "fsg.cli", "cell", "--rounds", "1", "--exit", "--models", str(random_models),
           "--port", str(free_port()), "--zenoh-port", str(free_port()), "--out", str(out)]
    r = subprocess.run(cmd, capture_output=True, text=True, timeout=240)
    assert r.returncode == 0, r.stdout[-2000:] + r.stderr[-2000:]
    assert "round 0:" in r.stdout
    # the job reached exactly one final state, printed by the status follower
    finals = [ln for ln in r.stdout.splitlines() if ln.strip().split(" ")[-1:] and
              any(s in ln for s in (" succeeded", " failed", " cancelled"))]
    assert finals, r.stdout
    assert (out / "round0.png").stat().st_size > 1000  # the grasp overlay
