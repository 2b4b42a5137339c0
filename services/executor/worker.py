"""The executor worker: one Zenoh session, plans in, status out, a robot adapter in between
(docs/architecture.md follows one plan through it).

Zenoh entities (keys of `fsg.keys`, cell = `config.cell`, id = `config.executor_id`):

- subscriber `fsg/<cell>/plans` (GraspPlan JSON) and `fsg/<cell>/control` (ControlCommand JSON);
- status events `fsg/<cell>/status/<job_id>` (StatusEvent JSON, seq 0, 1, ...; the last final),
  and a queryable on `fsg/<cell>/status/*` answering each job's latest event from the journal
  (so a client that subscribed late, or after a restart, can catch up);
- liveliness token `fsg/<cell>/executor/<id>` (declared once the robot is homed and ready);
- queryable `fsg/<cell>/executor/<id>/state` (ExecutorState JSON);
- for an adapter that offers them (the simulation): the camera and reset queryables of
  sim_services.py.

The rooms: intake.py (validation, journal, primitive choice; the intake thread), job_runner.py
(the job queue and the executor thread), status.py (one `publish`, journal and put together),
sim_services.py (the camera thread). Zenoh callbacks only enqueue (or answer the state snapshot).
"""

from __future__ import annotations

import logging
import threading

from fsg import keys
from fsg.schemas import ExecutorState, JobState, dumps

from .adapters.base import RobotAdapter
from .capabilities import SimControl
from .config import ExecutorConfig
from .grasp_sequence import rise_and_home
from .intake import Intake
from .job_runner import JobRunner
from .journal import Journal
from .sim_services import SimServices
from .status import StatusPublisher

log = logging.getLogger("fsg.executor")

INTERRUPTED = "interrupted: the executor stopped while the job was accepted or running"


class Worker:
    """Run with `start()`, stop with `stop()` (or `run_forever()` until `request_stop()`)."""

    def __init__(self, config: ExecutorConfig, adapter: RobotAdapter, journal: Journal | None = None):
        self.config = config
        self.adapter = adapter
        self.journal = journal
        self.hand = config.hand.constants()
        self.motion = config.motion
        self._stopping = threading.Event()
        self._stop_requested = threading.Event()
        self._threads: list[threading.Thread] = []
        self._entities: list = []
        self.session = None
        self._token = None
        self.status: StatusPublisher | None = None
        self.runner = JobRunner(adapter, self.motion, config.hand, None, config.queue_capacity, self._stopping)
        self.intake: Intake | None = None
        self.sim = SimServices(config.cell, config.executor_id, adapter, self.runner)
        self._state_label = "idle"

    @property
    def executed(self) -> list[str]:
        """Job ids whose motion started, in order (tests, metrics)."""
        return self.runner.executed

    # ------------------------------------------------------------------ lifecycle
    def start(self) -> Worker:
        import zenoh

        cfg = self.config
        if self.journal is None:
            self.journal = Journal(cfg.journal_path, cfg.executor_id)
        self.status = StatusPublisher(cfg.cell, cfg.executor_id, self.journal, self.runner.job_finished)
        self.runner.status = self.status
        self.intake = Intake(cfg, self.hand, self.journal, self.status, self.runner, self._stopping)
        self.adapter.connect()
        self.adapter.clear_stop()
        rise_and_home(self.adapter, self.motion)  # after a crash the arm may stand near the table
        if cfg.journal_retention_s > 0:
            pruned = self.journal.prune(cfg.journal_retention_s)
            if pruned:
                log.info("journal: %d finished jobs older than %.0f s pruned", pruned, cfg.journal_retention_s)
        self.session = self.status.session = zenoh.open(cfg.zenoh.to_zenoh_config())
        self._recover()
        self._declare_entities(self.session)
        loops = [("intake", self.intake.loop), ("executor", self.runner.loop)]
        if self.sim.offered:
            loops.append(("camera", self.sim.loop))
        for name, target in loops:
            t = threading.Thread(target=target, name=f"fsg-{name}", daemon=True)
            t.start()
            self._threads.append(t)
        self._token = self.session.liveliness().declare_token(keys.executor_liveliness(cfg.cell, cfg.executor_id))
        log.info("executor %s up: cell %s, adapter %s, zenoh %s listen=%s connect=%s", cfg.executor_id, cfg.cell,
                 self.adapter.name, cfg.zenoh.mode, cfg.zenoh.listen, cfg.zenoh.connect)
        return self

    def _declare_entities(self, s) -> None:
        cfg, offer = self.config, self.intake.offer
        self._entities += [
            s.declare_subscriber(keys.plans(cfg.cell), lambda smp: offer("plan", smp.payload.to_bytes())),
            s.declare_subscriber(keys.control(cfg.cell), lambda smp: offer("control", smp.payload.to_bytes())),
            s.declare_queryable(keys.executor_state(cfg.cell, cfg.executor_id), self._on_state_query),
            s.declare_queryable(keys.status_all(cfg.cell), self._on_status_query),
        ]
        self._entities += self.sim.declare(s)

    def request_stop(self) -> None:
        """Ask `run_forever` to return (safe from a signal handler)."""
        self._stop_requested.set()

    def run_forever(self) -> None:
        while not self._stop_requested.wait(0.2):
            pass
        self.stop()

    def stop(self, timeout: float = 30.0) -> None:
        """Abort the current job safely (interrupt, open, retreat, home: failed "aborted"), fail
        the queued ones, withdraw the liveliness token, close the session and the robot."""
        if self._stopping.is_set():
            return
        self._stopping.set()
        self._state_label = "stopping"
        if self._token is not None:
            self._token.undeclare()
            self._token = None
        for job in self.runner.drain():
            self.status.publish(job.plan.job_id, JobState.FAILED, reason="aborted: executor shutting down")
        if self.runner.current is not None:
            self.adapter.stop()
        if self.intake is not None:
            self.intake.inbox.put(("quit", b""))
        self.sim.inbox.put(("quit", None))
        for t in self._threads:
            t.join(timeout)
        for e in self._entities:
            try:
                e.undeclare()
            except Exception:  # noqa: BLE001 - closing anyway
                pass
        self._entities.clear()
        if self.session is not None:
            self.session.close()
            self.session = self.status.session = None
        try:
            self.adapter.disconnect()
        finally:
            if self.journal is not None:
                self.journal.close()
        log.info("executor %s stopped", self.config.executor_id)

    def __enter__(self):
        return self.start()

    def __exit__(self, *exc):
        self.stop()

    def _recover(self) -> None:
        for rec in self.journal.unfinished():
            log.warning("job %s was %s when the executor stopped: failed (interrupted)", rec.job_id, rec.state)
            self.status.publish(rec.job_id, JobState.FAILED, reason=INTERRUPTED,
                                detail={"state_at_interruption": rec.state})

    # ------------------------------------------------------------------ queries
    def snapshot(self) -> ExecutorState:
        cur = self.runner.current
        n = self.runner.queue_length()
        safety = self.adapter.safety_state().value if self.adapter.is_connected else "disconnected"
        label = self._state_label if self._stopping.is_set() else ("busy" if cur else "idle")
        if safety not in ("normal",) and label == "idle":
            label = "error"
        st = self.status
        return ExecutorState(executor_id=self.config.executor_id, adapter=self.adapter.name, state=label,
                             current_job=cur.plan.job_id if cur else None, queue_length=n,
                             queue_capacity=self.config.queue_capacity,
                             last_job=st.last_job if st else None, last_state=st.last_state if st else None,
                             safety=safety, objects_on_table=self._objects_on_table())

    def _objects_on_table(self) -> int | None:
        if not isinstance(self.adapter, SimControl):
            return None
        try:
            return self.adapter.objects_on_table()
        except Exception:  # noqa: BLE001 - a state query must answer
            return None

    def _on_state_query(self, query) -> None:
        query.reply(query.key_expr, dumps(self.snapshot()))

    def _on_status_query(self, query) -> None:
        try:
            job_id = keys.job_id_from_status_key(str(query.key_expr))
        except ValueError:
            return
        if "*" in job_id:
            return
        ev = self.journal.last_event(job_id)
        if ev is not None:
            query.reply(keys.status(self.config.cell, job_id), ev.encode())
