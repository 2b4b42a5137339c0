"""The job runner of the executor: a bounded queue of accepted jobs, run one at a time on the
robot adapter through `grasp_sequence.run_grasp`, each ending in exactly one final status event
(succeeded / failed with the reason / cancelled). Cancel and stop reach the queue and the running
motion here."""

from __future__ import annotations

import logging
import threading
import time
from collections import deque
from dataclasses import dataclass, field

from fsg.primitives import PrimitiveChoice
from fsg.schemas import ControlCommand, GraspPlan, JobState
from fsg.wire import primitive_out

from .adapters.base import AdapterError, MotionInterrupted, RobotAdapter, SafetyStop
from .capabilities import SimControl
from .grasp_sequence import GraspFailed, GraspTarget, MotionConfig, retreat, run_grasp
from .status import StatusPublisher

log = logging.getLogger("fsg.executor")


@dataclass
class Job:
    plan: GraspPlan
    choice: PrimitiveChoice
    cancel_reason: str | None = None


@dataclass(eq=False)
class JobRunner:
    """Run `loop()` in one thread; `stopping` (set by the worker) ends it. hand: the hand's settings
    (its squeeze: `pressure`, `flat_pressure`, 0..1); status: set before `loop()` runs."""

    adapter: RobotAdapter
    motion: MotionConfig
    hand: object
    status: StatusPublisher | None
    capacity: int
    stopping: threading.Event
    current: Job | None = None
    executed: list[str] = field(default_factory=list)  # job ids whose motion started, in order (tests, metrics)
    _jobs: deque[Job] = field(default_factory=deque, repr=False)
    _cv: threading.Condition = field(default_factory=threading.Condition, repr=False)

    # ------------------------------------------------------------------ queue
    def queue_length(self) -> int:
        with self._cv:
            return len(self._jobs)

    def is_full(self) -> bool:
        return self.queue_length() >= self.capacity

    def enqueue(self, job: Job) -> None:
        with self._cv:
            self._jobs.append(job)
            self._cv.notify_all()

    def drain(self) -> list[Job]:
        """Take every queued job out (the worker fails them when it stops)."""
        with self._cv:
            queued = list(self._jobs)
            self._jobs.clear()
            self._cv.notify_all()
        return queued

    def job_finished(self, job_id: str) -> None:
        """The final state of `job_id` is out: idle at once if it was the running one."""
        cur = self.current
        if cur is not None and cur.plan.job_id == job_id:
            self.current = None

    def cancel(self, cmd: ControlCommand) -> None:
        """Cancel one job (or, for "stop", every job): queued ones end at once, the running one
        is interrupted between control steps and ends cancelled."""
        reason = cmd.reason or ("cancelled by request" if cmd.command == "cancel" else "stop command")
        with self._cv:
            if cmd.command == "stop":
                cancelled = list(self._jobs)
                self._jobs.clear()
            else:
                cancelled = [j for j in self._jobs if j.plan.job_id == cmd.job_id]
                for j in cancelled:
                    self._jobs.remove(j)
        for j in cancelled:
            self.status.publish(j.plan.job_id, JobState.CANCELLED, reason=reason + " (before start)")
        cur = self.current
        if cur is not None and (cmd.command == "stop" or cur.plan.job_id == cmd.job_id):
            cur.cancel_reason = reason
            self.adapter.stop()

    def wait_idle(self, timeout: float = 15.0) -> bool:
        """True once no job runs or waits (False after `timeout` s)."""
        t_end = time.monotonic() + timeout
        while time.monotonic() < t_end:
            with self._cv:
                if self.current is None and not self._jobs:
                    return True
            time.sleep(0.05)
        return False

    # ------------------------------------------------------------------ execution
    def loop(self) -> None:
        while not self.stopping.is_set():
            with self._cv:
                if not self._jobs:
                    self._cv.wait(0.2)
                    continue
                job = self._jobs.popleft()
                self.current = job
            try:
                self.run(job)
            except Exception:  # noqa: BLE001 - never leave a job without a final state
                log.exception("job %s crashed", job.plan.job_id)
                self.status.publish(job.plan.job_id, JobState.FAILED, reason="executor error (see the executor log)")
            finally:
                self.current = None

    def _with_object(self, detail: dict | None = None) -> dict:
        """`detail` plus the object the simulated world judged (SimControl), if it knows one."""
        info = self.adapter.target_info() if isinstance(self.adapter, SimControl) else None
        return {**(detail or {}), **({"object": info} if info else {})}

    def run(self, job: Job) -> None:
        plan, choice = job.plan, job.choice
        jid = plan.job_id
        prim = primitive_out(choice)
        self.executed.append(jid)
        self.adapter.clear_stop()

        def report(state: JobState, detail: dict | None = None) -> None:
            self.status.publish(jid, state, primitive=prim if state == JobState.CLOSING else None, detail=detail)

        g = plan.grasp
        target = GraspTarget(g.x, g.y, g.yaw_rad, g.width_m)
        try:
            detail = run_grasp(self.adapter, target, choice, self.motion, report, self.hand.pressure,
                               self.hand.flat_pressure)
            self.adapter.home()
        except MotionInterrupted:
            if self.stopping.is_set() and job.cancel_reason is None:
                final, reason = JobState.FAILED, "aborted: executor shutting down"
            else:
                final, reason = JobState.CANCELLED, job.cancel_reason or "cancelled"
            self._recover_arm()
            self.status.publish(jid, final, reason=reason)
            return
        except GraspFailed as exc:
            self._recover_arm()
            self.status.publish(jid, JobState.FAILED, reason=str(exc), detail=self._with_object())
            return
        except SafetyStop as exc:
            self.status.publish(jid, JobState.FAILED, reason=f"safety: {exc}")
            return
        except AdapterError as exc:
            self._recover_arm()
            self.status.publish(jid, JobState.FAILED, reason=f"robot: {exc}")
            return
        if job.cancel_reason is not None:  # cancel arrived after the last motion
            self.status.publish(jid, JobState.CANCELLED, reason=job.cancel_reason + " (after completion)")
            return
        self.status.publish(jid, JobState.SUCCEEDED, detail=self._with_object(detail))

    def _recover_arm(self) -> None:
        try:
            retreat(self.adapter, self.motion)
        except AdapterError as exc:
            log.error("could not retreat after the job: %s", exc)
