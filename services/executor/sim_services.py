"""The simulation's Zenoh services, registered only for an adapter that offers them
(capabilities.Camera, capabilities.SimControl): the camera queryable
`fsg/<cell>/camera/<camera_id>/frame` (fsg.frames binary layout, captured with the arm at home,
out of view) and the reset queryable `fsg/<cell>/executor/<id>/sim/reset` (JSON {"families": [...],
"seed": n, "split": "test"}: clears the table and drops those objects; replies the spawned ones).
Both wait until no job runs; one thread answers them in turn."""

from __future__ import annotations

import json
import logging
import queue

from fsg import keys

from .capabilities import Camera, SimControl
from .inbox import serve_inbox
from .job_runner import JobRunner

log = logging.getLogger("fsg.executor")


class SimServices:
    def __init__(self, cell: str, executor_id: str, adapter, runner: JobRunner):
        self.cell = cell
        self.executor_id = executor_id
        self.adapter = adapter
        self.runner = runner
        self.inbox: queue.Queue = queue.Queue()

    @property
    def offered(self) -> bool:
        return isinstance(self.adapter, Camera) or isinstance(self.adapter, SimControl)

    def declare(self, session) -> list:
        """The queryables this adapter offers (none for a plain robot)."""
        entities = []
        if isinstance(self.adapter, Camera) and self.adapter.camera_id:
            entities.append(session.declare_queryable(keys.camera_frame(self.cell, self.adapter.camera_id),
                                                      lambda q: self.inbox.put(("frame", q))))
        if isinstance(self.adapter, SimControl):
            entities.append(session.declare_queryable(keys.sim_reset(self.cell, self.executor_id),
                                                      lambda q: self.inbox.put(("reset", q))))
        return entities

    def loop(self) -> None:
        serve_inbox(self.inbox, self._serve, "query")

    def _serve(self, kind: str, query) -> None:
        """Answer one query; an error goes back to the querier; the query is dropped in any case."""
        try:
            (self._serve_frame if kind == "frame" else self._serve_reset)(query)
        except Exception as exc:  # noqa: BLE001
            log.exception("camera query failed")
            try:
                query.reply_err(f"error: {exc}".encode())
            except Exception:  # noqa: BLE001
                pass
        finally:
            query.drop()

    def _serve_frame(self, query) -> None:
        from fsg.frames import encode_frame

        if not self.runner.wait_idle():
            query.reply_err(b"busy: a job is running (the arm is in the camera's view)")
            return
        query.reply(query.key_expr, encode_frame(self.adapter.capture_frame()))

    def _serve_reset(self, query) -> None:
        req = {}
        if query.payload is not None:
            raw = query.payload.to_bytes()
            if raw:
                req = json.loads(raw)
        if not self.runner.wait_idle():
            query.reply_err(b"busy: a job is running")
            return
        spawned = self.adapter.reset_scene(req.get("families", []), seed=int(req.get("seed", 0)),
                                           split=req.get("split", "test"))
        query.reply(query.key_expr, json.dumps({"objects": spawned}).encode())
