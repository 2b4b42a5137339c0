"""End to end: `fsg demo` (make run) starts the executor and the service as processes and runs the
pick loop: capture (Zenoh camera queryable) -> POST /grasp execute=true -> plan on Zenoh -> final
status, until the table is clear or 3 attempts in a row failed. Shipped models, headless PyBullet."""

import os
import re
import subprocess
import sys
import time

import httpx
import pytest
from fsg.net import free_port, wait_http

REPO = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
PICK = re.compile(r"^pick (\d+): (\w+) \((\S+)\), primitive (\w+): (picked|failed .*)$")
SUMMARY = re.compile(r"^summary: picked (\d+)/(\d+) objects in (\d+) attempts")


def _check_loop(stdout: str, objects: int) -> list[re.Match]:
    picks = [m for m in map(PICK.match, stdout.splitlines()) if m]
    summary = [m for m in map(SUMMARY.match, stdout.splitlines()) if m]
    assert len(summary) == 1, stdout[-3000:]
    picked, n, attempts = map(int, summary[0].groups())
    assert n == objects and attempts >= 1
    # every executed attempt printed its object class, primitive and result; the count adds up
    assert len(picks) <= attempts and sum(m.group(5) == "picked" for m in picks) == picked
    assert all(m.group(4) in ("flat_small", "normal") for m in picks)
    return picks


def test_demo_picks_three_objects_headless(tmp_path):
    out = tmp_path / "demo"
    cmd = [sys.executable, "-m", "fsg.cli", "demo", "--objects", "3", "--exit", "--models",
           os.path.join(REPO, "models"), "--port", str(free_port()), "--zenoh-port", str(free_port()),
           "--out", str(out), "--record", str(out / "demo.mcap")]
    r = subprocess.run(cmd, capture_output=True, text=True, timeout=400)
    assert r.returncode == 0, r.stdout[-3000:] + r.stderr[-3000:]
    assert re.search(r"^dropped 3 objects: ", r.stdout, re.M), r.stdout[-2000:]
    picks = _check_loop(r.stdout, 3)
    assert sum(m.group(5) == "picked" for m in picks) >= 1, r.stdout[-3000:]  # the shipped FSG model picks
    assert (out / "pick0.png").stat().st_size > 1000  # the grasp overlay of the first attempt
    _check_recording(out / "demo.mcap", picks)


def _check_recording(path, picks) -> None:
    """The recording of the loop, read back by fsg.recording: per attempt the frame, then the answer
    computed on it, then the plan and its job's status events in order up to the final one."""
    from fsg.recording import read_recording

    r = read_recording(path)
    frames, answers = r.frames(), r.topic("/grasp/answer")
    assert len(answers) >= len(picks) and len(frames) >= len(answers)
    assert frames[0].rgb.shape == (480, 640, 3) and frames[0].T_world_camera is not None
    seq_of_info = [m["seq"] for m in r.topic("/camera/info")]
    status = r.topic("/cell/status")
    for a in answers:
        assert a["frame_seq"] in seq_of_info and a["grasps"]
        if a["job_id"]:
            evs = [e for e in status if e["job_id"] == a["job_id"]]
            assert [e["seq"] for e in evs] == list(range(len(evs))) and evs[0]["state"] == "accepted"
            assert evs[-1]["state"] in ("succeeded", "failed", "cancelled")
            assert a["job_id"] in [p["job_id"] for p in r.topic("/cell/plans")]
    order = [e.topic for e in r.entries if e.topic in ("/camera/info", "/grasp/answer")]
    assert order[0] == "/camera/info" and order[1] == "/grasp/answer"


@pytest.mark.timeout(400)
def test_demo_attaches_to_a_running_cell(tmp_path):
    """What the compose `demo` profile runs: the loop against an executor and a service started
    on their own (here as loopback peers instead of clients of a router)."""
    zport, hport = free_port(), free_port()
    ep = f"tcp/127.0.0.1:{zport}"
    env = {**os.environ, "FSG_CELL": "cellx", "FSG_ZENOH_CONNECT": ep, "FSG_LOG_LEVEL": "WARNING",
           "FSG_MODELS_DIR": os.path.join(REPO, "models")}
    ex = subprocess.Popen([sys.executable, "-m", "fsg.cli", "executor", "run", "--adapter", "sim", "--cell", "cellx",
                           "--listen", ep, "--journal", str(tmp_path / "j.sqlite")], env=env)
    sv = None
    try:
        time.sleep(2)
        sv = subprocess.Popen([sys.executable, "-m", "fsg.cli", "serve", "--host", "127.0.0.1", "--port", str(hport)],
                              env=env)
        url = f"http://127.0.0.1:{hport}"
        wait_http(url + "/readyz")
        r = subprocess.run([sys.executable, "-m", "fsg.cli", "demo", "--url", url, "--connect", ep, "--cell", "cellx",
                            "--objects", "1", "--exit", "--out", str(tmp_path / "out")],
                           capture_output=True, text=True, timeout=300)
        assert r.returncode == 0, r.stdout[-3000:] + r.stderr[-3000:]
        _check_loop(r.stdout, 1)
        assert ex.poll() is None and sv.poll() is None  # attaching leaves the cell running
    finally:
        for p in (sv, ex):
            if p is not None and p.poll() is None:
                p.terminate()
                p.wait(timeout=30)


def test_ctrl_c_stops_the_cell_cleanly(tmp_path):
    """Without --exit the cell stays up with its URL printed; SIGINT (Ctrl-C) stops both processes."""
    import signal

    port = free_port()
    import threading

    # INFO logs of the cell's processes go to stderr (shown if this fails); stdout is drained throughout
    env = {**os.environ, "FSG_LOG_LEVEL": "INFO"}
    # SIGINT inherited as ignored (as in a background job of a non-interactive shell) must not matter
    p = subprocess.Popen([sys.executable, "-m", "fsg.cli", "demo", "--objects", "0", "--port", str(port),
                          "--zenoh-port", str(free_port()), "--models", os.path.join(REPO, "models"),
                          "--out", str(tmp_path)], stdout=subprocess.PIPE, text=True, env=env,
                         preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_IGN))
    lines, running = [], threading.Event()

    def drain():
        for line in p.stdout:
            lines.append(line)
            if line.startswith("cell running: service http://127.0.0.1:"):
                running.set()

    threading.Thread(target=drain, daemon=True).start()
    try:
        assert running.wait(180), lines
        assert httpx.get(f"http://127.0.0.1:{port}/readyz", timeout=5).status_code == 200
        t0 = time.monotonic()
        p.send_signal(signal.SIGINT)
        assert p.wait(timeout=120) == 0, lines
        assert time.monotonic() - t0 < 40, "the cell took more than its shutdown budget"
        with pytest.raises(httpx.HTTPError):  # the service went with it
            httpx.get(f"http://127.0.0.1:{port}/healthz", timeout=2)
    finally:
        if p.poll() is None:
            p.kill()


def test_killing_the_demo_takes_its_cell_down(tmp_path):
    """SIGKILL of `fsg demo` (no clean-up possible) still ends the executor and the service."""
    import signal

    port = free_port()
    p = subprocess.Popen([sys.executable, "-m", "fsg.cli", "demo", "--objects", "0", "--port", str(port),
                          "--zenoh-port", str(free_port()), "--models", os.path.join(REPO, "models"),
                          "--out", str(tmp_path)], stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True)
    try:
        for line in p.stdout:
            if line.startswith("cell running"):
                break
        wait_http(f"http://127.0.0.1:{port}/readyz", 30)
        p.send_signal(signal.SIGKILL)
        p.wait(timeout=10)
        t_end = time.monotonic() + 30
        while time.monotonic() < t_end:
            try:
                httpx.get(f"http://127.0.0.1:{port}/healthz", timeout=1)
            except httpx.HTTPError:
                break  # the orphaned service is gone
            time.sleep(0.3)
        else:
            raise AssertionError("the service outlived its demo process")
    finally:
        if p.poll() is None:
            p.kill()
