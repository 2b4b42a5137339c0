"""Every plan field that moves the arm is bounded by the cell's configuration (issue 16): one
refusal per field, its reason naming the field and the limit; the bounded inbox; the journal's
durability and pruning; start-up after a crash rises before homing; the UR adapter's own box."""

from __future__ import annotations

import math
import threading
import time
import uuid

import pytest
from fsg.schemas import FrameInfo, GraspPlan, PlanGrasp, PlanHeights
from fsg_executor.adapters.base import AdapterError, TcpPose
from fsg_executor.config import ExecutorConfig
from fsg_executor.intake import Intake, check_plan, plan_choice, wrapped
from fsg_executor.journal import Journal

from .fake_adapter import FakeAdapter


def plan(grasp=None, heights=None, frame=None, **kw) -> GraspPlan:
    g = dict(x=0.02, y=-0.03, z=0.05, yaw_rad=0.3, width_m=0.06)
    g.update(grasp or {})
    h = dict(predicted_m=0.05, measured_m=0.05)
    h.update(heights or {})
    return GraspPlan(job_id=uuid.uuid4().hex, grasp=PlanGrasp(**g), heights=PlanHeights(**h),
                     frame=FrameInfo(**(frame or {})), **kw)


def reason_of(p: GraspPlan, cfg: ExecutorConfig | None = None) -> str | None:
    cfg = cfg or ExecutorConfig()
    return plan_choice(p, cfg, cfg.hand.constants())[1]


def test_a_plain_and_a_primitive_plan_inside_the_bounds_pass():
    assert reason_of(plan()) is None
    assert reason_of(plan(use_primitives=False, z_rule="measured")) is None


@pytest.mark.parametrize("table_z", [-10.0, 10.0, 0.05, -0.05])
def test_table_z_must_be_the_cells_table(table_z):
    for p in (plan(frame={"table_z_m": table_z}), plan(frame={"table_z_m": table_z}, use_primitives=False)):
        r = reason_of(p)
        assert r is not None and r.startswith("frame.table_z_m:") and "within 0.020 m" in r


def test_a_small_table_offset_within_the_tolerance_passes():
    assert reason_of(plan(frame={"table_z_m": 0.01}, use_primitives=False)) is None


def test_plain_plans_z_inside_the_workspace():
    r = reason_of(plan(grasp={"z": 0.5}, use_primitives=False))
    assert r.startswith("grasp.z: 0.500 m outside the workspace [-0.030, 0.300]")


def test_plain_plans_closing_and_approach_height_inside_the_workspace():
    # z = 0.299 is inside the box, but closing (z - grip_depth) + the approach clearance is above it
    r = reason_of(plan(grasp={"z": 0.299}, use_primitives=False))
    assert r is not None and r.startswith("heights: approach height") and "z_max 0.300" in r


def test_primitive_plans_closing_height_inside_the_workspace():
    r = reason_of(plan(heights={"predicted_m": 0.45, "measured_m": 0.45}))
    assert r is not None and r.startswith("heights:") and "0.300" in r


@pytest.mark.parametrize("field,value,lo", [("predicted_m", 0.8, -0.05), ("predicted_m", -0.2, -0.05),
                                            ("measured_m", 0.8, -1.0), ("measured_m", -3.0, -1.0)])
def test_heights_within_physical_limits(field, value, lo):
    r = reason_of(plan(heights={field: value}))
    assert r.startswith(f"heights.{field}: {value:.3f} m is not a plausible object height [{lo:.3f}, 0.500]")


def test_sigma_within_limits():
    assert reason_of(plan(heights={"sigma_m": 2.0})).startswith("heights.sigma_m: 2.000 m above 0.500 m")


def test_yaw_bounded_and_wrapped():
    assert reason_of(plan(grasp={"yaw_rad": 1e6})).startswith("grasp.yaw_rad:")
    p = wrapped(plan(grasp={"yaw_rad": 3 * math.pi / 2}))
    assert p.grasp.yaw_rad == pytest.approx(-math.pi / 2)
    same = plan(grasp={"yaw_rad": 0.3})
    assert wrapped(same) is same


def test_stale_plans_are_refused_by_default():
    cfg = ExecutorConfig()
    assert cfg.stale_plan_s == 30.0
    r = check_plan(plan(created_at=time.time() - 120), cfg)
    assert r.startswith("created_at: plan is 120 s old, older than 30 s")
    assert check_plan(plan(created_at=time.time() + 120), cfg).startswith("created_at: plan is dated 120 s in the future")
    assert check_plan(plan(created_at=time.time() - 120), ExecutorConfig(stale_plan_s=0)) is None


class _Status:
    def __init__(self, journal):
        self.journal, self.events = journal, []

    def publish(self, job_id, state, **kw):
        self.events.append((job_id, state.value, kw.get("reason")))


def test_a_full_inbox_refuses_plans_with_one_failed_event_and_keeps_control():
    cfg = ExecutorConfig(inbox_capacity=2)
    journal = Journal(":memory:", "e1")
    status = _Status(journal)
    intake = Intake(cfg, cfg.hand.constants(), journal, status, runner=None, stopping=threading.Event())
    plans = [plan() for _ in range(4)]
    accepted = [intake.offer("plan", p.model_dump_json().encode()) for p in plans]
    assert accepted == [True, True, False, False]
    assert intake.offer("control", b'{"command": "stop"}') is True  # a stop is never refused for plans
    assert list(intake.overflow) == [plans[2].job_id, plans[3].job_id]
    intake.on_overflow(b"")
    assert [(j, s) for j, s, _ in status.events] == [(plans[2].job_id, "failed"), (plans[3].job_id, "failed")]
    assert status.events[0][2].startswith("inbox full: 2 messages")
    assert journal.get(plans[2].job_id).finished  # journalled: a redelivery is ignored
    journal.close()


def test_the_journal_syncs_fully_and_prunes_old_finished_jobs(tmp_path):
    j = Journal(tmp_path / "j.sqlite", "e1")
    assert j._db.execute("PRAGMA synchronous").fetchone()[0] == 2  # FULL
    j.accept("running")
    j.reject("old", "x")
    j.reject("new", "y")
    now = time.time()
    assert j.prune(3600, now=now + 7200) == 2  # both finished ones are old by then
    assert j.get("running") is not None and j.count() == 1  # unfinished jobs stay
    for i in range(5):
        j.reject(f"r{i}", "z")
    assert j.prune(3600, keep_max=2) == 3 and j.count() == 3
    j.close()


def test_start_up_rises_straight_up_before_homing_when_low():
    from fsg_executor.grasp_sequence import MotionConfig, rise_and_home

    a = FakeAdapter()
    a.connect()
    a._pose = TcpPose(0.05, 0.02, 0.01, 0.4)  # where a crash left it, near the table
    rise_and_home(a, MotionConfig())
    assert [c[0] for c in a.calls] == ["move_linear", "home"]
    up = a.calls[0][1][0]
    assert (up.x, up.y, up.z) == (0.05, 0.02, 0.25)


def test_the_worker_starts_by_rising_when_the_arm_stands_low(tmp_path):
    from fsg.net import free_port
    from fsg_executor.config import ZenohSettings
    from fsg_executor.worker import Worker

    a = FakeAdapter()
    a.connect()
    a._pose = TcpPose(0.0, 0.0, 0.02, 0.0)
    cfg = ExecutorConfig(executor_id="f1", journal_path=tmp_path / "j.sqlite",
                         zenoh=ZenohSettings(listen=[f"tcp/127.0.0.1:{free_port()}"]))
    w = Worker(cfg, a).start()
    try:
        assert [c[0] for c in a.calls[:2]] == ["move_linear", "home"] and a.calls[0][1][0].z == 0.25
    finally:
        w.stop()


def test_the_ur_adapter_refuses_targets_outside_its_own_box():
    from fsg_executor.adapters.ur_rtde import URRTDEAdapter

    from .fake_rtde import FakeRobot, FakeRTDEControlInterface, FakeRTDEReceiveInterface

    robot = FakeRobot()
    a = URRTDEAdapter("192.0.2.10", control_factory=lambda h: FakeRTDEControlInterface(h, robot=robot),
                      receive_factory=lambda h: FakeRTDEReceiveInterface(h, robot=robot), poll_s=0.002,
                      tcp_limits=((-0.2, 0.2), (-0.2, 0.2), (0.0, 0.4)))
    a.connect()
    try:
        before = len(robot.calls)
        with pytest.raises(AdapterError, match=r"z = -0.500 m outside the UR adapter's limits \[0.000, 0.400\]"):
            a.move_linear(TcpPose(0.0, 0.0, -0.5, 0.0), 0.25)
        with pytest.raises(AdapterError, match="x = 0.300 m outside"):
            a.move_linear(TcpPose(0.3, 0.0, 0.2, 0.0), 0.25)
        assert not [c for c in robot.calls[before:] if c[0] == "moveL"]
    finally:
        a.disconnect()


def test_the_ur_settings_give_the_adapter_its_box():
    from fsg_executor.config import ExecutorConfig as C

    cfg = C(adapter="ur-rtde", ur={"limit_z_max": 0.5})
    assert cfg.ur.tcp_limits()[2] == (-0.03, 0.5)


def test_the_ur_box_must_be_ordered():
    from pydantic import ValidationError

    with pytest.raises(ValidationError, match="limit_<axis>_min must be < limit_<axis>_max"):
        ExecutorConfig(ur={"limit_z_min": 1.0})
