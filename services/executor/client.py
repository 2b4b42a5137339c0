"""A small Python client of the executor for other cell software (the thin Zenoh helper).

    from fsg_executor.client import ExecutorClient
    with ExecutorClient(cell="cell1", connect=["tcp/127.0.0.1:7447"]) as c:
        events = c.execute(plan, timeout=60)        # publish, follow until final
        c.cancel(job_id); c.stop()                   # control
        c.state()                                    # ExecutorState of every executor
        frame = c.capture("sim0")                    # fsg.frames.RGBDFrame (simulation camera)
        answer = c.grasp("cam0", top_k=3)            # POST /grasp's JSON, over Zenoh (fsg.grasp_query)

Status is followed by a subscriber on `fsg/<cell>/status/<job_id>` plus a query of the
executor's status queryable (latest event), so events missed before subscribing (or during a
reconnection) are caught up. Events are de-duplicated and ordered by `seq`.
"""

from __future__ import annotations

import json
import threading
import time
from collections.abc import Callable

from fsg import keys
from fsg.schemas import ControlCommand, ExecutorState, GraspPlan, StatusEvent, dumps, loads
from fsg.zenoh_config import zenoh_config


class JobFollower:
    """Collects the status events of one job; `wait_final()` blocks until the final one."""

    def __init__(self, client: ExecutorClient, job_id: str, on_event: Callable[[StatusEvent], None] | None = None):
        self.client = client
        self.job_id = job_id
        self.on_event = on_event
        self._events: dict[int, StatusEvent] = {}
        self._cv = threading.Condition()
        self._sub = client.session.declare_subscriber(keys.status(client.cell, job_id),
                                                      lambda s: self._add(s.payload.to_bytes()))

    def _add(self, payload: bytes) -> None:
        try:
            ev = loads(StatusEvent, payload)
        except Exception:  # noqa: BLE001 - ignore foreign payloads
            return
        with self._cv:
            if ev.seq in self._events:
                return
            self._events[ev.seq] = ev
            self._cv.notify_all()
        if self.on_event:
            self.on_event(ev)

    @property
    def events(self) -> list[StatusEvent]:
        with self._cv:
            return [self._events[k] for k in sorted(self._events)]

    @property
    def final(self) -> StatusEvent | None:
        for ev in self.events:
            if ev.final:
                return ev
        return None

    def poll(self) -> None:
        """Ask the executors for the job's latest event (catch-up after missed publications)."""
        for payload in self.client._get(keys.status(self.client.cell, self.job_id), timeout=1.0):
            self._add(payload)

    def wait_for(self, predicate: Callable[[StatusEvent], bool], timeout: float) -> StatusEvent | None:
        t_end = time.monotonic() + timeout
        next_poll = time.monotonic() + 1.0
        while True:
            for ev in self.events:
                if predicate(ev):
                    return ev
            now = time.monotonic()
            if now >= t_end:
                return None
            if now >= next_poll:
                self.poll()
                next_poll = now + 1.0
                continue
            with self._cv:
                self._cv.wait(min(0.1, t_end - now))

    def wait_final(self, timeout: float = 120.0, *, idle: bool = False) -> StatusEvent:
        """The final event; TimeoutError after `timeout` s. idle: give up only when a whole
        `timeout` window brings no new event (a slow job that keeps reporting is not a hang)."""
        seen = len(self.events)
        while True:
            ev = self.wait_for(lambda e: e.final, timeout)
            if ev is not None:
                return ev
            now_seen = len(self.events)
            if not idle or now_seen == seen:
                quiet = "no new status" if idle else "no final status"
                raise TimeoutError(f"job {self.job_id}: {quiet} within {timeout:.0f} s "
                                   f"(got {[e.state.value for e in self.events]})")
            seen = now_seen

    def close(self) -> None:
        self._sub.undeclare()


class ExecutorClient:
    """One Zenoh session speaking the executor's keys (peer by default, multicast scouting off)."""

    def __init__(self, cell: str = keys.DEFAULT_CELL, *, connect: list[str] | None = None,
                 listen: list[str] | None = None, mode: str = "peer", multicast_scouting: bool = False,
                 session=None):
        import zenoh
        self.cell = cell
        self._grasp = None  # fsg.grasp_query.ZenohGraspClient, made on the first grasp()
        self._own = session is None
        self.session = session or zenoh.open(zenoh_config(mode, list(connect or []),
                                                          list(listen or []) if mode == "peer" else None,
                                                          multicast_scouting))

    def close(self) -> None:
        if self._own and self.session is not None:
            self.session.close()
            self.session = None

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    # ------------------------------------------------------------------ plans
    def publish_plan(self, plan: GraspPlan | dict | bytes) -> str:
        """Put a plan on `fsg/<cell>/plans`; returns its job id (bytes are sent as given)."""
        import zenoh
        if isinstance(plan, dict):
            plan = GraspPlan.model_validate(plan)
        payload = plan if isinstance(plan, bytes) else dumps(plan)
        self.session.put(keys.plans(self.cell), payload, congestion_control=zenoh.CongestionControl.BLOCK)
        return plan.job_id if isinstance(plan, GraspPlan) else json.loads(payload).get("job_id")

    def follow(self, job_id: str, on_event: Callable[[StatusEvent], None] | None = None) -> JobFollower:
        return JobFollower(self, job_id, on_event)

    def execute(self, plan: GraspPlan, timeout: float = 120.0, on_event=None, idle: bool = False) -> list[StatusEvent]:
        """Subscribe, publish, wait for the final state (`JobFollower.wait_final`); the ordered events."""
        f = self.follow(plan.job_id, on_event)
        try:
            time.sleep(0.05)  # let the subscription propagate
            self.publish_plan(plan)
            f.wait_final(timeout, idle=idle)
            return f.events
        finally:
            f.close()

    def last_status(self, job_id: str, timeout: float = 2.0) -> StatusEvent | None:
        out = [loads(StatusEvent, p) for p in self._get(keys.status(self.cell, job_id), timeout)]
        return max(out, key=lambda e: e.seq) if out else None

    # ------------------------------------------------------------------ control
    def cancel(self, job_id: str, reason: str | None = None) -> None:
        self._control(ControlCommand(command="cancel", job_id=job_id, reason=reason))

    def stop(self, reason: str | None = None) -> None:
        self._control(ControlCommand(command="stop", reason=reason))

    def _control(self, cmd: ControlCommand) -> None:
        import zenoh
        self.session.put(keys.control(self.cell), dumps(cmd), congestion_control=zenoh.CongestionControl.BLOCK)

    # ------------------------------------------------------------------ queries
    def executors(self, timeout: float = 2.0) -> list[str]:
        """Ids of the executors whose liveliness token is up."""
        out = []
        for r in self.session.liveliness().get(keys.executor_liveliness_all(self.cell), timeout=timeout):
            if r.ok is not None:
                out.append(keys.executor_id_from_liveliness_key(str(r.ok.key_expr)))
        return sorted(out)

    def wait_for_executor(self, executor_id: str | None = None, timeout: float = 30.0) -> str:
        t_end = time.monotonic() + timeout
        while time.monotonic() < t_end:
            ids = self.executors(timeout=1.0)
            if ids and (executor_id is None or executor_id in ids):
                return executor_id or ids[0]
            time.sleep(0.1)
        raise TimeoutError(f"no executor {executor_id or ''} alive in cell {self.cell} after {timeout:.0f} s")

    def state(self, executor_id: str = "*", timeout: float = 2.0) -> list[ExecutorState]:
        key = keys.executor_state_all(self.cell) if executor_id == "*" else keys.executor_state(self.cell, executor_id)
        return [loads(ExecutorState, p) for p in self._get(key, timeout)]

    def capture(self, camera_id: str, timeout: float = 20.0):
        """One RGB-D frame (fsg.frames.RGBDFrame) from a camera queryable."""
        from fsg.frames import decode_frame
        for r in self.session.get(keys.camera_frame(self.cell, camera_id), timeout=timeout):
            if r.ok is not None:
                return decode_frame(r.ok.payload.to_bytes())
            raise RuntimeError(f"camera {camera_id}: {r.err.payload.to_bytes().decode(errors='replace')}")
        raise TimeoutError(f"camera {camera_id} did not answer within {timeout:.0f} s")

    def grasp(self, camera_id: str | None = None, frame=None, **options) -> dict:
        """Ranked grasps from the cell's inference service over Zenoh (`fsg/<cell>/grasp`): for the
        latest frame of `camera_id` or for `frame` (fsg.frames.RGBDFrame); options and errors of
        fsg.grasp_query.ZenohGraspClient.grasp_reply (top_k, model, execute, timeout s, ...)."""
        from fsg.grasp_query import ZenohGraspClient

        if self._grasp is None:
            self._grasp = ZenohGraspClient(self.session, self.cell)
        return self._grasp.grasp(camera_id, frame, **options)

    def reset_scene(self, executor_id: str, families: list[str], seed: int = 0, split: str = "test",
                    timeout: float = 30.0) -> list[dict]:
        """Simulation: clear the executor's table and drop one object of each family."""
        key = keys.sim_reset(self.cell, executor_id)
        body = json.dumps({"families": families, "seed": seed, "split": split}).encode()
        for r in self.session.get(key, payload=body, timeout=timeout):
            if r.ok is not None:
                return json.loads(r.ok.payload.to_bytes())["objects"]
            raise RuntimeError(r.err.payload.to_bytes().decode(errors="replace"))
        raise TimeoutError(f"executor {executor_id} did not answer the reset")

    def _get(self, key: str, timeout: float) -> list[bytes]:
        out = []
        for r in self.session.get(key, timeout=timeout):
            if r.ok is not None:
                out.append(r.ok.payload.to_bytes())
        return out
