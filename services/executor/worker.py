"""The executor worker: one Zenoh session, plans in, status out, a robot adapter in between.

Zenoh entities (keys of `fsg.keys`, cell = `config.cell`, id = `config.executor_id`):

- subscriber `fsg/<cell>/plans` (GraspPlan JSON) and `fsg/<cell>/control` (ControlCommand JSON);
- status events `fsg/<cell>/status/<job_id>` (StatusEvent JSON, seq 0, 1, ...; the last final),
  and a queryable on `fsg/<cell>/status/*` answering each job's latest event from the journal
  (so a client that subscribed late, or after a restart, can catch up);
- liveliness token `fsg/<cell>/executor/<id>` (declared once the robot is homed and ready);
- queryable `fsg/<cell>/executor/<id>/state` (ExecutorState JSON);
- with a camera-serving adapter (simulation): queryable `fsg/<cell>/camera/<camera_id>/frame`
  (fsg.frames binary layout, captured with the arm at home, out of view) and
  `fsg/<cell>/executor/<id>/sim/reset` (JSON {"families": [...], "seed": n, "split": "test"}:
  clears the table and drops those objects, families of the split or names of the executor's
  objects file; replies the spawned objects).

Threads: Zenoh callbacks only enqueue (or answer the state snapshot). The intake thread
validates plans, journals them (at most once per job id, across restarts), publishes
"accepted" or a failed status naming the reason, and handles cancel / stop. The executor thread
runs one job at a time through `sequence.run_grasp`. The camera thread renders frames.
"""

from __future__ import annotations

import json
import logging
import math
import queue
import threading
import time
from collections import deque
from dataclasses import dataclass

from fsg import keys
from fsg.geometry import GeometryError
from fsg.primitives import select_primitive
from fsg.schemas import (
    ControlCommand,
    ExecutorState,
    GraspPlan,
    JobState,
    PrimitiveOut,
    StatusEvent,
    dumps,
    loads,
)
from pydantic import ValidationError

from .adapters.base import AdapterError, MotionInterrupted, RobotAdapter, SafetyStop
from .config import ExecutorConfig
from .journal import Journal
from .sequence import GraspFailed, GraspTarget, retreat, run_grasp

log = logging.getLogger("fsg.executor")

INTERRUPTED = "interrupted: the executor stopped while the job was accepted or running"


def validation_reason(exc: ValidationError) -> str:
    """'field.path: message; ...' of a pydantic error (names the offending field)."""
    parts = []
    for e in exc.errors()[:3]:
        loc = ".".join(str(x) for x in e.get("loc", ())) or "plan"
        parts.append(f"{loc}: {e.get('msg', 'invalid')}")
    return "invalid plan: " + "; ".join(parts)


@dataclass
class Job:
    plan: GraspPlan
    choice: object  # fsg.primitives.PrimitiveChoice
    cancel_reason: str | None = None


class Worker:
    """Run with `start()`, stop with `stop()` (or `run_forever()` until `request_stop()`)."""

    def __init__(self, config: ExecutorConfig, adapter: RobotAdapter, journal: Journal | None = None):
        self.config = config
        self.adapter = adapter
        self.journal = journal
        self.hand = config.hand.constants()
        self.motion = config.motion.motion(config.hand.pressure, config.hand.flat_pressure)
        self._inbox: queue.Queue = queue.Queue()
        self._camera_inbox: queue.Queue = queue.Queue()
        self._jobs: deque[Job] = deque()
        self._jobs_cv = threading.Condition()
        self._current: Job | None = None
        self._stopping = threading.Event()
        self._stop_requested = threading.Event()
        self._pub_lock = threading.Lock()
        self._threads: list[threading.Thread] = []
        self._entities: list = []
        self.session = None
        self._token = None
        self.last_job: str | None = None
        self.last_state: JobState | None = None
        self.executed: list[str] = []  # job ids whose motion started, in order (tests, metrics)
        self._state_label = "idle"

    # ------------------------------------------------------------------ lifecycle
    def start(self) -> Worker:
        import zenoh
        cfg = self.config
        if self.journal is None:
            self.journal = Journal(cfg.journal_path, cfg.executor_id)
        self.adapter.connect()
        self.adapter.clear_stop()
        self.adapter.home()
        self.session = zenoh.open(cfg.zenoh.to_zenoh_config())
        self._recover()
        s = self.session
        self._entities += [
            s.declare_subscriber(keys.plans(cfg.cell), lambda smp: self._inbox.put(("plan", smp.payload.to_bytes()))),
            s.declare_subscriber(keys.control(cfg.cell),
                                 lambda smp: self._inbox.put(("control", smp.payload.to_bytes()))),
            s.declare_queryable(keys.executor_state(cfg.cell, cfg.executor_id), self._on_state_query),
            s.declare_queryable(keys.status_all(cfg.cell), self._on_status_query),
        ]
        if self.adapter.camera_id:
            self._entities.append(s.declare_queryable(keys.camera_frame(cfg.cell, self.adapter.camera_id),
                                                      lambda q: self._camera_inbox.put(("frame", q))))
            self._entities.append(s.declare_queryable(self.sim_reset_key(cfg.cell, cfg.executor_id),
                                                      lambda q: self._camera_inbox.put(("reset", q))))
        for name, target in (("intake", self._intake_loop), ("executor", self._executor_loop),
                             ("camera", self._camera_loop)):
            t = threading.Thread(target=target, name=f"fsg-{name}", daemon=True)
            t.start()
            self._threads.append(t)
        self._token = s.liveliness().declare_token(keys.executor_liveliness(cfg.cell, cfg.executor_id))
        log.info("executor %s up: cell %s, adapter %s, zenoh %s listen=%s connect=%s", cfg.executor_id, cfg.cell,
                 self.adapter.name, cfg.zenoh.mode, cfg.zenoh.listen, cfg.zenoh.connect)
        return self

    @staticmethod
    def sim_reset_key(cell: str, executor_id: str) -> str:
        return keys.sim_reset(cell, executor_id)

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
        with self._jobs_cv:
            queued = list(self._jobs)
            self._jobs.clear()
            self._jobs_cv.notify_all()
        for job in queued:
            self._publish(job.plan.job_id, JobState.FAILED, reason="aborted: executor shutting down")
        if self._current is not None:
            self.adapter.stop()
        self._inbox.put(("quit", b""))
        self._camera_inbox.put(("quit", None))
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
            self.session = None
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

    # ------------------------------------------------------------------ status
    def _publish(self, job_id: str, state: JobState, *, reason: str | None = None,
                 primitive: PrimitiveOut | None = None, detail: dict | None = None) -> StatusEvent | None:
        import zenoh
        with self._pub_lock:
            try:
                seq = self.journal.next_seq(job_id)
            except KeyError:
                return None
            ev = StatusEvent(job_id=job_id, seq=seq, state=state, executor_id=self.config.executor_id,
                             reason=reason, primitive=primitive, detail=detail or {})
            if state.is_final:
                if not self.journal.finish(job_id, state.value, reason):
                    return None  # already final: exactly one final event per job
                cur = self._current
                if cur is not None and cur.plan.job_id == job_id:
                    self._current = None  # idle as soon as the final state is out
            else:
                self.journal.set_state(job_id, state.value)
            self.journal.set_last_event(job_id, dumps(ev).decode())
            self.last_job, self.last_state = job_id, state
            if self.session is not None:
                self.session.put(keys.status(self.config.cell, job_id), dumps(ev),
                                 congestion_control=zenoh.CongestionControl.BLOCK)
        log.info("job %s seq %d %s%s", job_id, seq, state.value, f" ({reason})" if reason else "")
        return ev

    def _recover(self) -> None:
        for rec in self.journal.unfinished():
            log.warning("job %s was %s when the executor stopped: failed (interrupted)", rec.job_id, rec.state)
            self._publish(rec.job_id, JobState.FAILED, reason=INTERRUPTED,
                          detail={"state_at_interruption": rec.state})

    # ------------------------------------------------------------------ queries
    def snapshot(self) -> ExecutorState:
        cur = self._current
        with self._jobs_cv:
            n = len(self._jobs)
        safety = self.adapter.safety_state().value if self.adapter.is_connected else "disconnected"
        label = self._state_label if self._stopping.is_set() else ("busy" if cur else "idle")
        if safety not in ("normal",) and label == "idle":
            label = "error"
        return ExecutorState(executor_id=self.config.executor_id, adapter=self.adapter.name, state=label,
                             current_job=cur.plan.job_id if cur else None, queue_length=n,
                             queue_capacity=self.config.queue_capacity, last_job=self.last_job,
                             last_state=self.last_state, safety=safety,
                             objects_on_table=self._objects_on_table())

    def _objects_on_table(self) -> int | None:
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

    # ------------------------------------------------------------------ intake
    def _intake_loop(self) -> None:
        while True:
            kind, payload = self._inbox.get()
            if kind == "quit":
                return
            try:
                if kind == "plan":
                    self._on_plan(payload)
                elif kind == "control":
                    self._on_control(payload)
            except Exception:  # noqa: BLE001 - the intake must survive any message
                log.exception("error handling a %s message", kind)

    def _on_plan(self, payload: bytes) -> None:
        if self._stopping.is_set():
            return
        try:
            plan = loads(GraspPlan, payload)
        except ValidationError as exc:
            job_id = _raw_job_id(payload)
            reason = validation_reason(exc)
            if job_id is None:
                log.warning("dropped a plan without a usable job_id: %s", reason)
                return
            if self.journal.reject(job_id, reason):
                self._publish_rejection(job_id, reason)
            return
        reason = self.validate(plan)
        if reason is None:
            try:
                h = plan.heights
                choice = select_primitive(h.predicted_m, h.measured_m, self.hand, rule=plan.z_rule,
                                          h_sigma=h.sigma_m) if plan.use_primitives else None
            except GeometryError as exc:
                reason = f"invalid heights: {exc}"
            ws = self.config.workspace
            if choice is not None and not ws.z_min <= choice.close_height <= ws.z_max:
                reason = (f"heights: closing height {choice.close_height:.3f} m outside the workspace "
                          f"[{ws.z_min:.3f}, {ws.z_max:.3f}]")
        if reason is not None:
            if self.journal.reject(plan.job_id, reason, plan.model_dump_json()):
                self._publish_rejection(plan.job_id, reason)
            else:
                log.info("duplicate plan %s ignored", plan.job_id)
            return
        if choice is None:  # plain GG-CNN execution: close at the depth-derived height
            choice = _plain_choice(plan, self.hand)
        with self._jobs_cv:
            full = len(self._jobs) >= self.config.queue_capacity
        if full:
            reason = f"queue full ({self.config.queue_capacity} jobs waiting)"
            if self.journal.reject(plan.job_id, reason, plan.model_dump_json()):
                self._publish_rejection(plan.job_id, reason)
            return
        if not self.journal.accept(plan.job_id, plan.model_dump_json()):
            log.info("duplicate plan %s ignored (already accepted or finished)", plan.job_id)
            return
        self._publish(plan.job_id, JobState.ACCEPTED, primitive=_primitive_out(choice),
                      detail={"queue_position": len(self._jobs)})
        with self._jobs_cv:
            self._jobs.append(Job(plan, choice))
            self._jobs_cv.notify_all()

    def _publish_rejection(self, job_id: str, reason: str) -> None:
        # reject() inserted the row as final already: publish its one (final) event directly.
        import zenoh
        with self._pub_lock:
            seq = self.journal.next_seq(job_id)
            ev = StatusEvent(job_id=job_id, seq=seq, state=JobState.FAILED, executor_id=self.config.executor_id,
                             reason=reason)
            self.journal.set_last_event(job_id, dumps(ev).decode())
            self.last_job, self.last_state = job_id, JobState.FAILED
            if self.session is not None:
                self.session.put(keys.status(self.config.cell, job_id), dumps(ev),
                                 congestion_control=zenoh.CongestionControl.BLOCK)
        log.info("job %s rejected: %s", job_id, reason)

    def validate(self, plan: GraspPlan) -> str | None:
        """None when the plan may run, else the reason (names the field)."""
        cfg = self.config
        if plan.cell != cfg.cell:
            return f"cell: plan is for cell {plan.cell!r}, this executor serves {cfg.cell!r}"
        if plan.frame is None or plan.frame.frame_id != "world":
            return "frame: frame info missing (the grasp must be in the world frame)"
        g, ws = plan.grasp, cfg.workspace
        # With the primitives the closing height comes from the heights (h*, h_m), not from the
        # depth-derived z (a specular spike may put it below the table): z is checked only for
        # plain execution, where it decides how deep the hand goes.
        axes = (("x", g.x), ("y", g.y)) + ((("z", g.z),) if not plan.use_primitives else ())
        for axis, v in axes:
            lo, hi = getattr(ws, f"{axis}_min"), getattr(ws, f"{axis}_max")
            if not lo <= v <= hi:
                return f"grasp.{axis}: {v:.3f} m outside the workspace [{lo:.3f}, {hi:.3f}]"
        hand = cfg.hand
        if not hand.min_width <= g.width_m <= hand.max_width:
            return (f"grasp.width_m: {g.width_m * 1000:.1f} mm outside the hand's range "
                    f"[{hand.min_width * 1000:.1f}, {hand.max_width * 1000:.1f}] mm")
        if not (plan.heights.predicted_m >= -0.05 and plan.heights.predicted_m <= 0.5):
            return f"heights.predicted_m: {plan.heights.predicted_m:.3f} m is not a plausible object height"
        if cfg.stale_plan_s > 0 and time.time() - plan.created_at > cfg.stale_plan_s:
            return f"created_at: plan is older than {cfg.stale_plan_s:.0f} s"
        return None

    def _on_control(self, payload: bytes) -> None:
        try:
            cmd = loads(ControlCommand, payload)
        except ValidationError as exc:
            log.warning("ignored control message: %s", validation_reason(exc).replace("invalid plan", "invalid"))
            return
        reason = cmd.reason or ("cancelled by request" if cmd.command == "cancel" else "stop command")
        cancelled: list[Job] = []
        with self._jobs_cv:
            if cmd.command == "stop":
                cancelled = list(self._jobs)
                self._jobs.clear()
            else:
                cancelled = [j for j in self._jobs if j.plan.job_id == cmd.job_id]
                for j in cancelled:
                    self._jobs.remove(j)
        for j in cancelled:
            self._publish(j.plan.job_id, JobState.CANCELLED, reason=reason + " (before start)")
        cur = self._current
        if cur is not None and (cmd.command == "stop" or cur.plan.job_id == cmd.job_id):
            cur.cancel_reason = reason
            self.adapter.stop()

    # ------------------------------------------------------------------ execution
    def _executor_loop(self) -> None:
        while not self._stopping.is_set():
            with self._jobs_cv:
                if not self._jobs:
                    self._jobs_cv.wait(0.2)
                    continue
                job = self._jobs.popleft()
                self._current = job
            try:
                self._run(job)
            except Exception:  # noqa: BLE001 - never leave a job without a final state
                log.exception("job %s crashed", job.plan.job_id)
                self._publish(job.plan.job_id, JobState.FAILED, reason="executor error (see the executor log)")
            finally:
                self._current = None

    def _run(self, job: Job) -> None:
        plan, choice = job.plan, job.choice
        jid = plan.job_id
        prim = _primitive_out(choice)
        self.executed.append(jid)
        self.adapter.clear_stop()

        def report(state: JobState, detail: dict | None = None) -> None:
            self._publish(jid, state, primitive=prim if state == JobState.CLOSING else None, detail=detail)

        g = plan.grasp
        target = GraspTarget(g.x, g.y, g.yaw_rad, g.width_m)
        def with_object(d: dict | None = None) -> dict:
            info = self.adapter.target_info()
            return {**(d or {}), **({"object": info} if info else {})}

        try:
            detail = run_grasp(self.adapter, target, choice, self.motion, report)
            self.adapter.home()
        except MotionInterrupted:
            if self._stopping.is_set() and job.cancel_reason is None:
                final, reason = JobState.FAILED, "aborted: executor shutting down"
            else:
                final, reason = JobState.CANCELLED, job.cancel_reason or "cancelled"
            self._recover_arm()
            self._publish(jid, final, reason=reason)
            return
        except GraspFailed as exc:
            self._recover_arm()
            self._publish(jid, JobState.FAILED, reason=str(exc), detail=with_object())
            return
        except SafetyStop as exc:
            self._publish(jid, JobState.FAILED, reason=f"safety: {exc}")
            return
        except AdapterError as exc:
            self._recover_arm()
            self._publish(jid, JobState.FAILED, reason=f"robot: {exc}")
            return
        if job.cancel_reason is not None:  # cancel arrived after the last motion
            self._publish(jid, JobState.CANCELLED, reason=job.cancel_reason + " (after completion)")
            return
        self._publish(jid, JobState.SUCCEEDED, detail=with_object(detail))

    def _recover_arm(self) -> None:
        try:
            retreat(self.adapter, self.motion)
        except AdapterError as exc:
            log.error("could not retreat after the job: %s", exc)

    # ------------------------------------------------------------------ camera
    def _camera_loop(self) -> None:
        while True:
            kind, query = self._camera_inbox.get()
            if kind == "quit":
                return
            try:
                if kind == "frame":
                    self._serve_frame(query)
                elif kind == "reset":
                    self._serve_reset(query)
            except Exception as exc:  # noqa: BLE001
                log.exception("camera query failed")
                try:
                    query.reply_err(f"error: {exc}".encode())
                except Exception:  # noqa: BLE001
                    pass
            finally:
                query.drop()

    def _wait_idle(self, timeout: float = 15.0) -> bool:
        t_end = time.monotonic() + timeout
        while time.monotonic() < t_end:
            with self._jobs_cv:
                if self._current is None and not self._jobs:
                    return True
            time.sleep(0.05)
        return False

    def _serve_frame(self, query) -> None:
        from fsg.frames import encode_frame
        if not self._wait_idle():
            query.reply_err(b"busy: a job is running (the arm is in the camera's view)")
            return
        frame = self.adapter.capture_frame()
        query.reply(query.key_expr, encode_frame(frame))

    def _serve_reset(self, query) -> None:
        req = {}
        if query.payload is not None:
            raw = query.payload.to_bytes()
            if raw:
                req = json.loads(raw)
        if not self._wait_idle():
            query.reply_err(b"busy: a job is running")
            return
        spawned = reset_scene(self.adapter, families=req.get("families", []), seed=int(req.get("seed", 0)),
                              split=req.get("split", "test"))
        query.reply(query.key_expr, json.dumps({"objects": spawned}).encode())


def reset_scene(adapter, families, seed: int = 0, split: str = "test") -> list[dict]:
    """Simulation only: clear the table and drop one object per name: the user object of that name
    (`adapter.user_objects`, from `--objects-file`), else a seeded object of that family of the split."""
    import numpy as np
    from fsg.sim.objects import object_library
    world = getattr(adapter, "world", None)
    if world is None:
        raise AdapterError("this adapter has no simulated world")
    lib = object_library(split)
    user = getattr(adapter, "user_objects", None) or {}
    rng = np.random.default_rng(seed)
    specs = []
    for fam in families:
        if fam in user:
            specs.append(user[fam])
            continue
        pool = [s for s in lib if s.family == fam]
        if not pool:
            names = f" nor a user object ({', '.join(sorted(user))})" if user else ""
            raise ValueError(f"no object family {fam!r} in split {split!r}{names}")
        specs.append(pool[int(rng.integers(len(pool)))])
    with adapter.lock:
        world.remove_all()
        ids = world.spawn(specs, rng) if specs else []
    out = []
    for b, s in zip(ids, specs, strict=True):
        (x, y, z), _ = world.object_pose(b)
        out.append({"body_id": b, "shape_id": s.shape_id, "family": s.family, "categories": sorted(s.categories),
                    "position": [x, y, z]})
    return out


def _raw_job_id(payload: bytes) -> str | None:
    try:
        jid = json.loads(payload).get("job_id")
    except Exception:  # noqa: BLE001
        return None
    if isinstance(jid, str):
        try:
            keys.segment(jid, "job_id")
            return jid if len(jid) <= 128 else None
        except ValueError:
            return None
    return None


def _primitive_out(choice) -> PrimitiveOut:
    return PrimitiveOut(id=int(choice.primitive), name=choice.name, close_height_m=float(choice.close_height),
                        reason=choice.reason)


def _plain_choice(plan: GraspPlan, hand):
    """use_primitives=false: close at the depth-derived grasp height (paper's baselines)."""
    from fsg.primitives import Primitive, PrimitiveChoice
    z = plan.grasp.z - plan.frame.table_z_m
    close = max(hand.z1, z - hand.grip_depth) if math.isfinite(z) else hand.z1
    return PrimitiveChoice(Primitive.NORMAL, close, f"plain execution: close {close * 1000:.1f} mm above the table "
                           "(depth-derived height)", False)
