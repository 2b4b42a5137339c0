"""The executor worker built into a caller's SimWorld, for benchmarks and demos in one process.

It is the real Worker (Zenoh peer on a free loopback port, SQLite journal, PyBullet UR5 + soft
gripper through SimAdapter); the caller shares the world so it can drop the trial objects, and
talks to the worker only through Zenoh (ExecutorClient). Use `scene()` around any direct change
of the world so it never races the worker's stepping.
"""

from __future__ import annotations

import contextlib
import tempfile
from pathlib import Path

from fsg.net import free_port
from fsg_executor.adapters.sim import SimAdapter
from fsg_executor.client import ExecutorClient
from fsg_executor.config import ExecutorConfig, ZenohSettings
from fsg_executor.worker import Worker


class InProcessExecutor:
    def __init__(self, world, cell: str = "bench", executor_id: str = "bench", journal_dir: str | None = None,
                 **config_overrides):
        self._tmp = tempfile.TemporaryDirectory(prefix="fsg-exec-") if journal_dir is None else None
        jdir = Path(journal_dir or self._tmp.name)
        endpoint = f"tcp/127.0.0.1:{free_port()}"
        self.config = ExecutorConfig(cell=cell, executor_id=executor_id, journal_path=jdir / "journal.sqlite",
                                     zenoh=ZenohSettings(mode="peer", listen=[endpoint]), **config_overrides)
        self.adapter = SimAdapter(world=world)
        self.worker = Worker(self.config, self.adapter).start()
        self.client = ExecutorClient(cell, connect=[endpoint])
        self.client.wait_for_executor(executor_id, timeout=30.0)

    @contextlib.contextmanager
    def scene(self):
        with self.adapter.lock:
            yield self.adapter.world

    def execute(self, plan, timeout_s: float = 120.0) -> dict:
        """Publish `plan`, wait for its final status; returns the final event as a dict plus the states.
        TimeoutError only after `timeout_s` without any new event: a benchmark on a loaded machine
        runs slower than real time, which is not a hang."""
        events = self.client.execute(plan, timeout=timeout_s, idle=True)
        final = events[-1]
        d = final.model_dump(mode="json")
        d["states"] = [e.state.value for e in events]
        if final.primitive is None:
            prim = next((e.primitive for e in events if e.primitive is not None), None)
            d["primitive"] = prim.model_dump(mode="json") if prim else None
        return d

    def close(self) -> None:
        self.client.close()
        self.worker.stop()
        self.adapter.disconnect()
        if self._tmp is not None:
            self._tmp.cleanup()
