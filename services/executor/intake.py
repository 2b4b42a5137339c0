"""Intake of the executor: plans and control commands off Zenoh, validated (the reason names the
field), journalled at most once per job id across restarts, the primitive chosen
(fsg.primitives.choose_primitive), then "accepted" and queued, or one "failed" event."""

from __future__ import annotations

import json
import logging
import queue
import threading
import time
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


def check_plan(plan: GraspPlan, cfg: ExecutorConfig) -> str | None:
    """None when the plan may run on this executor, else the reason (names the field)."""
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


def plan_choice(plan: GraspPlan, cfg: ExecutorConfig, hand: HandConstants) -> tuple[PrimitiveChoice | None, str | None]:
    """(the primitive choice, None) for a plan that may run, else (None, the reason). With the
    primitives the closing height must lie inside the workspace's z range."""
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
    if plan.use_primitives and not ws.z_min <= choice.close_height <= ws.z_max:
        return None, (f"heights: closing height {choice.close_height:.3f} m outside the workspace "
                      f"[{ws.z_min:.3f}, {ws.z_max:.3f}]")
    return choice, None


@dataclass
class Intake:
    """Run `loop()` in one thread; Zenoh callbacks only `put` (kind, payload) into `inbox`."""

    cfg: ExecutorConfig
    hand: HandConstants
    journal: Journal
    status: StatusPublisher
    runner: JobRunner
    stopping: threading.Event
    inbox: queue.Queue = field(default_factory=queue.Queue)

    def loop(self) -> None:
        serve_inbox(self.inbox, lambda kind, payload: {"plan": self.on_plan, "control": self.on_control}[kind](payload))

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
