"""The cell's parts as real child processes on loopback, for fault tests and the soak benchmark
(`fsg bench soak`): a Zenoh router, the executor (`fsg executor run`, sim adapter) and the
inference service (`fsg serve`), each a client of the router, each one SIGKILLed and started
again on the same endpoint / journal / port as a fault.

The router is an in-process Zenoh router (the eclipse-zenoh package's, the release of the
compose file's router image) in its own Python process:
`python -m fsg_tools.cell_processes router ENDPOINT [CONFIG]`; multicast scouting off.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

from fsg.net import free_port, wait_http


class ChildProcess:
    """A child process started by `start()` (its output to `log`), killed or stopped on demand."""

    def __init__(self, log: Path | None = None):
        self.proc: subprocess.Popen | None = None
        self.log = log
        self.starts = 0

    def argv(self) -> list[str]:
        raise NotImplementedError

    def env(self) -> dict[str, str]:
        return {**os.environ, "OMP_NUM_THREADS": "1"}

    def start(self):
        out = open(self.log, "a") if self.log else subprocess.DEVNULL  # noqa: SIM115 - the child holds it
        self.proc = subprocess.Popen(self.argv(), env=self.env(), stdout=out, stderr=subprocess.STDOUT,
                                     stdin=subprocess.DEVNULL)
        if self.log:
            out.close()
        self.starts += 1
        return self

    @property
    def alive(self) -> bool:
        return self.proc is not None and self.proc.poll() is None

    def kill(self) -> None:
        """SIGKILL: no goodbye to anyone (its sockets are closed by the OS)."""
        if self.alive:
            self.proc.send_signal(signal.SIGKILL)
        if self.proc is not None:
            self.proc.wait(30)

    def stop(self, timeout: float = 30.0) -> None:
        """SIGTERM, then SIGKILL after `timeout` s."""
        if self.alive:
            self.proc.terminate()
            try:
                self.proc.wait(timeout)
            except subprocess.TimeoutExpired:
                self.kill()


class RouterProcess(ChildProcess):
    """A Zenoh router listening on `endpoint` (default a free loopback port)."""

    def __init__(self, endpoint: str | None = None, config_file: Path | None = None, log: Path | None = None):
        super().__init__(log)
        self.endpoint = endpoint or f"tcp/127.0.0.1:{free_port()}"
        self.config_file = config_file

    def argv(self) -> list[str]:
        return [sys.executable, "-m", "fsg_tools.cell_processes", "router", self.endpoint,
                *([str(self.config_file)] if self.config_file else [])]

    def wait_listening(self, timeout: float = 30.0) -> None:
        import socket

        host, port = self.endpoint.split("/", 1)[1].rsplit(":", 1)
        t_end = time.monotonic() + timeout
        while time.monotonic() < t_end:
            if not self.alive:
                raise RuntimeError(f"router {self.endpoint} exited with {self.proc.returncode}")
            try:
                socket.create_connection((host, int(port)), timeout=1).close()
                return
            except OSError:
                time.sleep(0.05)
        raise RuntimeError(f"router {self.endpoint} not listening after {timeout:.0f} s")


class ExecutorProcess(ChildProcess):
    """`fsg executor run --adapter sim` as a client of the router at `endpoint`."""

    def __init__(self, endpoint: str, journal: Path, executor_id: str = "exec1", cell: str = "cell1",
                 hold_s: float | None = None, log: Path | None = None, extra_env: dict | None = None):
        super().__init__(log)
        self.endpoint, self.journal, self.executor_id, self.cell = endpoint, journal, executor_id, cell
        self.hold_s = hold_s
        self.extra_env = extra_env or {}

    def argv(self) -> list[str]:
        return [sys.executable, "-m", "fsg.cli", "executor", "run", "--adapter", "sim", "--cell", self.cell,
                "--executor-id", self.executor_id, "--mode", "client", "--connect", self.endpoint,
                "--journal", str(self.journal), "--sensor", "ideal",
                *(["--hold-s", str(self.hold_s)] if self.hold_s is not None else [])]

    def env(self) -> dict[str, str]:
        return {**super().env(), **self.extra_env}


class ServiceProcess(ChildProcess):
    """`fsg serve` on a free loopback port; a client of the router at `endpoint` (None: execute off)."""

    def __init__(self, models_dir: Path, endpoint: str | None, cell: str = "cell1", model: str = "fsg",
                 log: Path | None = None, extra_env: dict | None = None):
        super().__init__(log)
        self.models_dir, self.endpoint, self.cell, self.model = models_dir, endpoint, cell, model
        self.port = free_port()
        self.url = f"http://127.0.0.1:{self.port}"
        self.extra_env = extra_env or {}

    def argv(self) -> list[str]:
        return [sys.executable, "-m", "fsg.cli", "serve", "--port", str(self.port), "--models", str(self.models_dir),
                "--model", self.model, "--cell", self.cell,
                *(["--zenoh-connect", self.endpoint] if self.endpoint else ["--no-execute"])]

    def env(self) -> dict[str, str]:
        env = {**super().env(), "FSG_LOG_LEVEL": "WARNING", "FSG_DEFAULT_MODEL": self.model, **self.extra_env}
        if self.endpoint:
            env["FSG_ZENOH_MODE"] = "client"
        return env

    def wait_ready(self, timeout: float = 120.0) -> None:
        wait_http(self.url + "/readyz", timeout, proc=self.proc)


class EventLog:
    """Every status event of a cell as it arrives (duplicates kept), from one wildcard subscriber
    of `session`, declared before any plan is put; `audit` checks each job's history."""

    def __init__(self, session, cell: str = "cell1"):
        import threading

        from fsg import keys
        from fsg.schemas import StatusEvent, loads

        self.events: dict[str, list] = {}
        self._cv = threading.Condition()

        def on_sample(sample) -> None:
            try:
                ev = loads(StatusEvent, sample.payload.to_bytes())
            except Exception:  # noqa: BLE001 - a foreign payload is no event of ours
                return
            with self._cv:
                self.events.setdefault(ev.job_id, []).append(ev)
                self._cv.notify_all()

        self._sub = session.declare_subscriber(keys.status_all(cell), on_sample)

    def of(self, job_id: str) -> list:
        with self._cv:
            return list(self.events.get(job_id, []))

    def add(self, ev) -> None:
        """An event caught up another way (the executor's status queryable)."""
        with self._cv:
            self.events.setdefault(ev.job_id, []).append(ev)
            self._cv.notify_all()

    def wait_final(self, job_id: str, timeout: float):
        """The job's final event (the first one seen), or None after `timeout` s."""
        t_end = time.monotonic() + timeout
        with self._cv:
            while True:
                final = next((e for e in self.events.get(job_id, []) if e.final), None)
                left = t_end - time.monotonic()
                if final is not None or left <= 0:
                    return final
                self._cv.wait(min(left, 0.2))

    def audit(self, job_id: str) -> dict:
        """{"finals": distinct final events, "runs": distinct 'accepted' events (one per execution),
        "motions": distinct 'moving' events,
        "conflicts": seqs seen with two different states, "after_final": events after the final}."""
        evs = self.of(job_id)
        by_seq: dict[int, set] = {}
        for e in evs:
            by_seq.setdefault(e.seq, set()).add(e.state.value)
        finals = {e.seq for e in evs if e.final}
        last_final = min(finals) if finals else None
        return {"finals": len(finals), "runs": len({e.seq for e in evs if e.state.value == "accepted"}),
                "motions": len({e.seq for e in evs if e.state.value == "moving"}),
                "conflicts": sorted(k for k, v in by_seq.items() if len(v) > 1),
                "after_final": 0 if last_final is None else sum(1 for k in by_seq if k > last_final),
                "final_state": None if last_final is None else next(iter(by_seq[last_final])),
                "final_reason": next((e.reason for e in evs if e.final and e.seq == last_final), None),
                "events": len(evs)}

    def close(self) -> None:
        self._sub.undeclare()


def _router_main(endpoint: str, config_file: str | None = None) -> int:
    import threading

    import zenoh
    from fsg.zenoh_config import zenoh_config

    router = zenoh.open(zenoh_config("router", None, [endpoint], False, config_file))
    done = threading.Event()
    signal.signal(signal.SIGTERM, lambda *_: done.set())
    print(f"router listening on {endpoint}", flush=True)
    try:
        while not done.wait(1.0):
            pass
    except KeyboardInterrupt:
        pass
    router.close()
    return 0


if __name__ == "__main__":
    if len(sys.argv) in (3, 4) and sys.argv[1] == "router":
        raise SystemExit(_router_main(*sys.argv[2:]))
    print("usage: python -m fsg_tools.cell_processes router ENDPOINT [ZENOH_CONFIG]", file=sys.stderr)
    raise SystemExit(2)
