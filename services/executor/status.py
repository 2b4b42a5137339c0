"""Status publishing of the executor: one `publish` that journals each event and puts it on
`fsg/<cell>/status/<job_id>` (StatusEvent JSON, seq 0, 1, ...; exactly one final event per job)."""

from __future__ import annotations

import logging
import threading
from collections.abc import Callable

from fsg import keys
from fsg.schemas import JobState, PrimitiveOut, StatusEvent, dumps

from .journal import Journal

log = logging.getLogger("fsg.executor")


class StatusPublisher:
    """Journal, then put, under one lock (events of a job leave in `seq` order). `session` is the
    worker's Zenoh session (None: journal only); `on_final(job_id)` runs when a job's final state
    is journalled."""

    def __init__(self, cell: str, executor_id: str, journal: Journal, on_final: Callable[[str], None]):
        self.cell = cell
        self.executor_id = executor_id
        self.journal = journal
        self.on_final = on_final
        self.session = None
        self.last_job: str | None = None
        self.last_state: JobState | None = None
        self._lock = threading.Lock()

    def publish(self, job_id: str, state: JobState, *, reason: str | None = None,
                primitive: PrimitiveOut | None = None, detail: dict | None = None,
                rejected: bool = False) -> StatusEvent | None:
        """The next event of `job_id`; None when the job is unknown or already final. `rejected`:
        the journal holds the job as rejected (final) already, this is its one event."""
        with self._lock:
            try:
                seq = self.journal.next_seq(job_id)
            except KeyError:
                return None
            ev = StatusEvent(job_id=job_id, seq=seq, state=state, executor_id=self.executor_id,
                             reason=reason, primitive=primitive, detail=detail or {})
            if not rejected:
                if state.is_final:
                    if not self.journal.finish(job_id, state.value, reason):
                        return None  # already final: exactly one final event per job
                    self.on_final(job_id)
                else:
                    self.journal.set_state(job_id, state.value)
            self.journal.set_last_event(job_id, dumps(ev).decode())
            self.last_job, self.last_state = job_id, state
            if self.session is not None:
                import zenoh

                self.session.put(keys.status(self.cell, job_id), dumps(ev),
                                 congestion_control=zenoh.CongestionControl.BLOCK)
        if rejected:
            log.info("job %s rejected: %s", job_id, reason)
        else:
            log.info("job %s seq %d %s%s", job_id, seq, state.value, f" ({reason})" if reason else "")
        return ev
