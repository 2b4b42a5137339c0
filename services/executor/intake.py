"""Intake of the executor: plans and control commands off Zenoh, validated (the reason names the
field), journalled at most once per job id across restarts, the primitive chosen
(fsg.primitives.choose_primitive), then "accepted" and queued, or one "failed" event."""

from __future__ import annotations

import json
import logging
import math
import queue
import threading
import time
from collections import deque
from dataclasses import dataclass, field

from fsg import keys
from fsg.geometry import GeometryError
from fsg.primitives import HandConstants, PrimitiveChoice, choose_primitive
from fsg.schemas import ControlCommand, GraspPlan, JobState, loads
from fsg.wire import primitive_out
from pydantic import ValidationError

from .config import ExecutorConfig
from .inbox import serve_inbox
from .job_runner import Job, JobRunner
from .journal import Journal
from .status import StatusPublisher

log = logging.getLogger("fsg.executor")


def validation_reason(exc: ValidationError) -> str:
    """'field.path: message; ...' of a pydantic error (names the offending field)."""
    parts = []
    for e in exc.errors()[:3]:
        loc = ".".join(str(x) for x in e.get("loc", ())) or "plan"
        parts.append(f"{loc}: {e.get('msg', 'invalid')}")
    return "invalid plan: " + "; ".join(parts)


def raw_job_id(payload: bytes) -> str | None:
    """The job id of a payload that is no valid plan, if it has a usable one (to report on)."""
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


# Physical bounds of a plan's heights above the table (m): an object standing at most this tall
# (the hand's reach under the transfer height); h* a few cm below the table at worst; a depth
# reading (h_m) may be a specular spike well below the table (the primitives ignore it there),
# but not below the floor; a spread no larger than the range itself.
HEIGHT_MIN_M = -0.05
MEASURED_MIN_M = -1.0
HEIGHT_MAX_M = 0.5
SIGMA_MAX_M = 0.5
YAW_MAX_RAD = 8 * math.pi  # |yaw| beyond a few turns is no angle a planner meant; smaller ones wrap


def check_plan(plan: GraspPlan, cfg: ExecutorConfig, now: float | None = None) -> str | None:
    """None when the plan may run on this executor, else the reason (names the field and the limit).
    Every field that moves the arm is bounded by the cell's configuration (workspace, table, hand)."""
    if plan.cell != cfg.cell:
        return f"cell: plan is for cell {plan.cell!r}, this executor serves {cfg.cell!r}"
    if plan.frame is None or plan.frame.frame_id != "world":
        return "frame: frame info missing (the grasp must be in the world frame)"
    g, ws = plan.grasp, cfg.workspace
    tz = plan.frame.table_z_m
    if abs(tz) > ws.table_z_tolerance:
        return (f"frame.table_z_m: {tz:.3f} m is not the cell's table (z = 0.000 within "
                f"{ws.table_z_tolerance:.3f} m)")
    # With the primitives the closing height comes from the heights (h*, h_m), not from the
    # depth-derived z (a specular spike may put it below the table): z is checked only for
    # plain execution, where it decides how deep the hand goes.
    axes = (("x", g.x), ("y", g.y)) + ((("z", g.z),) if not plan.use_primitives else ())
    for axis, v in axes:
        lo, hi = getattr(ws, f"{axis}_min"), getattr(ws, f"{axis}_max")
        if not lo <= v <= hi:
            return f"grasp.{axis}: {v:.3f} m outside the workspace [{lo:.3f}, {hi:.3f}]"
    if abs(g.yaw_rad) > YAW_MAX_RAD:
        return f"grasp.yaw_rad: {g.yaw_rad:.3g} rad outside [-{YAW_MAX_RAD:.2f}, {YAW_MAX_RAD:.2f}]"
    hand = cfg.hand
    if not hand.min_width <= g.width_m <= hand.max_width:
        return (f"grasp.width_m: {g.width_m * 1000:.1f} mm outside the hand's range "
                f"[{hand.min_width * 1000:.1f}, {hand.max_width * 1000:.1f}] mm")
    h = plan.heights
    for name, v, lo in (("predicted_m", h.predicted_m, HEIGHT_MIN_M), ("measured_m", h.measured_m, MEASURED_MIN_M)):
        if v is not None and not lo <= v <= HEIGHT_MAX_M:
            return f"heights.{name}: {v:.3f} m is not a plausible object height [{lo:.3f}, {HEIGHT_MAX_M:.3f}]"
    if h.sigma_m is not None and h.sigma_m > SIGMA_MAX_M:
        return f"heights.sigma_m: {h.sigma_m:.3f} m above {SIGMA_MAX_M:.3f} m"
    if cfg.stale_plan_s > 0:
        age = (time.time() if now is None else now) - plan.created_at
        if age > cfg.stale_plan_s:
            return f"created_at: plan is {age:.0f} s old, older than {cfg.stale_plan_s:.0f} s"
        if age < -cfg.stale_plan_s:
            return f"created_at: plan is dated {-age:.0f} s in the future (clock skew > {cfg.stale_plan_s:.0f} s)"
    return None


def plan_choice(plan: GraspPlan, cfg: ExecutorConfig, hand: HandConstants) -> tuple[PrimitiveChoice | None, str | None]:
    """(the primitive choice, None) for a plan that may run, else (None, the reason). For plain and
    primitive plans alike the closing height and the approach above it must lie inside the
    workspace's z range."""
    reason = check_plan(plan, cfg)
    if reason is not None:
        return None, reason
    h = plan.heights
    try:
        choice = choose_primitive(h.predicted_m, h.measured_m, hand, use_primitives=plan.use_primitives,
                                  rule=plan.z_rule, h_sigma=h.sigma_m,
                                  z_above_table_m=plan.grasp.z - plan.frame.table_z_m)
    except GeometryError as exc:
        return None, f"invalid heights: {exc}"
    ws = cfg.workspace
    if not (math.isfinite(choice.close_height) and ws.z_min <= choice.close_height <= ws.z_max):
        return None, (f"heights: closing height {choice.close_height:.3f} m outside the workspace "
                      f"[{ws.z_min:.3f}, {ws.z_max:.3f}]")
    approach = choice.close_height + cfg.motion.approach_clearance
    if approach > ws.z_max:
        return None, (f"heights: approach height {approach:.3f} m (closing + {cfg.motion.approach_clearance:.3f}) "
                      f"above the workspace's z_max {ws.z_max:.3f}")
    return choice, None


def wrapped(plan: GraspPlan) -> GraspPlan:
    """The plan with its yaw wrapped into (-pi, pi] (the arm turns the short way)."""
    y = plan.grasp.yaw_rad
    if -math.pi < y <= math.pi:
        return plan
    yaw = math.atan2(math.sin(y), math.cos(y))
    return plan.model_copy(update={"grasp": plan.grasp.model_copy(update={"yaw_rad": yaw})})


@dataclass
class Intake:
    """Run `loop()` in one thread; Zenoh callbacks only `offer` (kind, payload) to `inbox`, which holds
    at most `cfg.inbox_capacity` messages: a plan beyond it is refused (one failed event, "inbox
    full") once the intake thread gets to it, a control message is always kept (a stop must arrive)
    up to a hard cap of 4 x the capacity."""

    cfg: ExecutorConfig
    hand: HandConstants
    journal: Journal
    status: StatusPublisher
    runner: JobRunner
    stopping: threading.Event
    inbox: queue.Queue = field(default_factory=queue.Queue)
    overflow: deque = field(default_factory=lambda: deque(maxlen=1024))  # job ids refused while full

    def offer(self, kind: str, payload: bytes) -> bool:
        """From a Zenoh callback: queue the message, or (inbox full) note a plan's job id to refuse.
        Never blocks, never touches the journal or the session."""
        n, cap = self.inbox.qsize(), self.cfg.inbox_capacity
        if (kind == "plan" and n >= cap) or n >= 4 * cap:
            jid = raw_job_id(payload) if kind == "plan" else None
            if jid is not None:
                wake = not self.overflow
                self.overflow.append(jid)
                if wake:  # one marker wakes the loop; the loop also drains after each message
                    self.inbox.put(("overflow", b""))
            log.warning("inbox full (%d messages): %s dropped", n, kind)
            return False
        self.inbox.put((kind, payload))
        return True

    def loop(self) -> None:
        handlers = {"plan": self.on_plan, "control": self.on_control, "overflow": self.on_overflow}

        def handle(kind, payload):
            handlers[kind](payload)
            if self.overflow:
                self.on_overflow(b"")

        serve_inbox(self.inbox, handle)

    def on_overflow(self, _payload: bytes) -> None:
        while self.overflow:
            jid = self.overflow.popleft()
            self._reject(jid, f"inbox full: {self.cfg.inbox_capacity} messages were waiting for the intake")

    def _reject(self, job_id: str, reason: str, plan_json: str | None = None) -> bool:
        """Journal the rejection (once per job id) and publish its one failed event."""
        if not self.journal.reject(job_id, reason, plan_json):
            return False
        self.status.publish(job_id, JobState.FAILED, reason=reason, rejected=True)
        return True

    def on_plan(self, payload: bytes) -> None:
        if self.stopping.is_set():
            return
        try:
            plan = loads(GraspPlan, payload)
        except ValidationError as exc:
            job_id, reason = raw_job_id(payload), validation_reason(exc)
            if job_id is None:
                log.warning("dropped a plan without a usable job_id: %s", reason)
            else:
                self._reject(job_id, reason)
            return
        plan = wrapped(plan)
        choice, reason = plan_choice(plan, self.cfg, self.hand)
        if reason is not None:
            if not self._reject(plan.job_id, reason, plan.model_dump_json()):
                log.info("duplicate plan %s ignored", plan.job_id)
            return
        if self.runner.is_full():
            self._reject(plan.job_id, f"queue full ({self.cfg.queue_capacity} jobs waiting)", plan.model_dump_json())
            return
        if not self.journal.accept(plan.job_id, plan.model_dump_json()):
            log.info("duplicate plan %s ignored (already accepted or finished)", plan.job_id)
            return
        self.status.publish(plan.job_id, JobState.ACCEPTED, primitive=primitive_out(choice),
                            detail={"queue_position": self.runner.queue_length()})
        self.runner.enqueue(Job(plan, choice))

    def on_control(self, payload: bytes) -> None:
        try:
            cmd = loads(ControlCommand, payload)
        except ValidationError as exc:
            log.warning("ignored control message: %s", validation_reason(exc).replace("invalid plan", "invalid"))
            return
        self.runner.cancel(cmd)
