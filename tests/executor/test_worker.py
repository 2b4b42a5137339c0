"""Integration: real Zenoh peers on loopback + the real PyBullet adapter (UR5 + soft gripper)."""

from __future__ import annotations

import json
import time

import numpy as np
import pytest
from fsg.schemas import GraspPlan, JobState, PlanGrasp, StatusEvent, dumps

from .helpers import Cell, family_spec, place, truth_plan

FULL = ["accepted", "moving", "approaching", "closing", "lifting", "placing", "succeeded"]


def _states(events: list[StatusEvent]) -> list[str]:
    return [e.state.value for e in events]


def _assert_well_formed(events: list[StatusEvent]) -> None:
    assert [e.seq for e in events] == list(range(len(events)))
    assert sum(e.final for e in events) == 1 and events[-1].final
    stamps = [e.stamp for e in events]
    assert stamps == sorted(stamps)


def test_opaque_box_succeeds_with_the_full_ordered_sequence(cell):
    spec = family_spec("box")
    body = place(cell.world, spec)
    events = cell.client.execute(truth_plan(cell.world, body, spec), timeout=60)
    assert _states(events) == FULL, [(e.state.value, e.reason) for e in events]
    _assert_well_formed(events)
    closing = events[3]
    assert closing.primitive is not None and closing.primitive.id == 2
    assert closing.primitive.close_height_m == pytest.approx(closing.detail["close_height_m"])
    assert cell.world.is_in_basket(body)
    assert cell.client.last_status(events[0].job_id).state == JobState.SUCCEEDED
    st = cell.client.state("exec1")[0]
    assert st.state == "idle" and st.last_state == JobState.SUCCEEDED and st.adapter == "sim"
    # the final event names the object the world judged; the box left the table for the basket
    assert events[-1].detail["object"]["shape_id"] == spec.shape_id
    assert st.objects_on_table == 0


def test_flat_object_uses_primitive_1_and_tall_object_primitive_2(cell):
    flat = family_spec("card")
    assert flat.dims[2] < 0.005
    body = place(cell.world, flat, x=-0.04, y=0.03)
    ev = cell.client.execute(truth_plan(cell.world, body, flat), timeout=60)
    assert _states(ev) == FULL, [(e.state.value, e.reason) for e in ev]
    assert ev[3].primitive.id == 1 and ev[3].primitive.name == "flat_small"
    assert ev[3].primitive.close_height_m == pytest.approx(cell.config.hand.z1)
    assert ev[3].detail["close_while_lifting"] is True

    tall = family_spec("bottle")
    assert tall.dims[2] > 0.10
    body = place(cell.world, tall, x=0.05, y=0.0)
    plan = truth_plan(cell.world, body, tall)
    ev = cell.client.execute(plan, timeout=60)
    assert _states(ev) == FULL, [(e.state.value, e.reason) for e in ev]
    assert ev[3].primitive.id == 2
    # Primitive 2 closes grip_depth below the top (h* = h_m = truth here): well above the table.
    top = plan.heights.predicted_m
    assert ev[3].primitive.close_height_m == pytest.approx(top - cell.config.hand.grip_depth, abs=1e-6)
    assert ev[3].primitive.close_height_m > 0.05


def test_plan_outside_the_workspace_fails_and_the_arm_never_moves(cell):
    before_count = cell.adapter.motion_count
    before_pose = cell.adapter.tcp_pose()
    plan = GraspPlan(job_id="far-away", grasp=PlanGrasp(x=0.45, y=0.0, z=0.02, yaw_rad=0.0, width_m=0.04),
                     heights={"predicted_m": 0.02, "measured_m": 0.02}, frame={})
    ev = cell.client.execute(plan, timeout=20)
    assert _states(ev) == ["failed"]
    assert "grasp.x" in ev[0].reason and "outside the workspace" in ev[0].reason
    assert cell.adapter.motion_count == before_count
    assert cell.adapter.tcp_pose().distance(before_pose) < 1e-4


@pytest.mark.parametrize("mutate, field", [
    (lambda d: d.update(schema_version=2), "schema_version"),
    (lambda d: d.pop("frame"), "frame"),
    (lambda d: d["grasp"].update(width_m=0.13), "grasp.width_m"),  # the object (w - 16 mm) passes no 110 mm gap
])
def test_invalid_plans_fail_naming_the_field(cell, mutate, field):
    plan = GraspPlan(job_id=f"bad-{field.replace('.', '-')}", grasp=PlanGrasp(x=0.0, y=0.0, z=0.02, yaw_rad=0.0,
                                                                            width_m=0.04),
                     heights={"predicted_m": 0.02}, frame={})
    raw = json.loads(dumps(plan))
    mutate(raw)
    f = cell.client.follow(plan.job_id)
    time.sleep(0.05)
    cell.client.publish_plan(json.dumps(raw).encode())
    final = f.wait_final(20)
    f.close()
    assert final.state == JobState.FAILED and field in final.reason
    assert cell.adapter.motion_count == 0 or cell.worker.executed == []


def test_the_same_plan_published_twice_executes_once(cell):
    spec = family_spec("box")
    body = place(cell.world, spec)
    plan = truth_plan(cell.world, body, spec, job_id="dup-1")
    f = cell.client.follow(plan.job_id)
    time.sleep(0.05)
    cell.client.publish_plan(plan)
    cell.client.publish_plan(plan)
    f.wait_final(60)
    cell.client.publish_plan(plan)  # and once more after it finished
    time.sleep(0.5)
    ev = f.events
    f.close()
    assert _states(ev) == FULL
    _assert_well_formed(ev)
    assert cell.worker.executed == ["dup-1"]


def test_cancel_during_approach_ends_cancelled(cell):
    spec = family_spec("box")
    body = place(cell.world, spec)
    plan = truth_plan(cell.world, body, spec, job_id="cancel-me")
    sent = []

    def on_event(e):
        if e.state == JobState.APPROACHING and not sent:
            sent.append(1)
            cell.client.cancel(plan.job_id, reason="operator")

    f = cell.client.follow(plan.job_id, on_event)
    time.sleep(0.05)
    cell.adapter.realtime = True  # real-time pacing: the approach lasts long enough to be cancelled
    try:
        cell.client.publish_plan(plan)
        final = f.wait_final(60)
    finally:
        cell.adapter.realtime = False
    ev = f.events
    f.close()
    assert final.state == JobState.CANCELLED and "operator" in final.reason
    assert "closing" not in _states(ev)
    _assert_well_formed(ev)
    # The arm retreated: above the table, the object not in the basket.
    assert cell.adapter.tcp_pose().z > 0.2 and not cell.world.is_in_basket(body)


def test_bounded_queue_rejects_when_full(tmp_path):
    c = Cell(tmp_path, queue_capacity=1, hold_s=6.0)  # the first job holds 6 s (simulated)
    try:
        spec = family_spec("box")
        body = place(c.world, spec)
        plans = [truth_plan(c.world, body, spec, job_id=f"q{i}") for i in range(3)]
        fs = [c.client.follow(p.job_id) for p in plans]
        time.sleep(0.05)
        c.client.publish_plan(plans[0])
        assert fs[0].wait_for(lambda e: e.state == JobState.MOVING, 20) is not None
        c.client.publish_plan(plans[1])  # waits in the queue (capacity 1)
        c.client.publish_plan(plans[2])  # rejected
        finals = [f.wait_final(90) for f in fs]
        for f in fs:
            f.close()
        assert finals[2].state == JobState.FAILED and "queue full" in finals[2].reason
        assert [e.state.value for e in fs[2].events] == ["failed"]
        assert finals[0].state == JobState.SUCCEEDED
        assert c.worker.executed == ["q0", "q1"]
    finally:
        c.close()


def test_camera_queryable_serves_a_frame_with_the_arm_out_of_view(cell):
    spec = family_spec("box")
    place(cell.world, spec)
    frame = cell.client.capture("sim0")
    assert frame.rgb.shape == (480, 640, 3) and frame.depth.shape == (480, 640)
    assert frame.T_world_camera is not None and frame.table_plane is not None
    # Depth at the image centre is about the table (1 m) or the object on it.
    assert 0.9 < float(frame.depth_m()[240, 320]) <= 1.01
    _, _, seg = cell.world.render()
    crop = seg[90:390, 170:470]
    assert not np.isin(crop, [cell.adapter.arm.body, cell.adapter.gripper.body]).any()


def test_sim_reset_queryable_drops_objects(cell):
    objs = cell.client.reset_scene("exec1", ["coin", "box"], seed=3)
    assert [o["family"] for o in objs] == ["coin", "box"]
    assert all(abs(o["position"][0]) <= 0.15 and abs(o["position"][1]) <= 0.15 for o in objs)
    assert len(cell.world.object_ids) == 2
    assert cell.client.state("exec1")[0].objects_on_table == 2


def test_liveliness_disappears_when_the_worker_stops(tmp_path):
    from fsg_executor.client import ExecutorClient
    c = Cell(tmp_path, executor_id="live1")
    watcher = ExecutorClient("cell1", connect=[c.endpoint])
    try:
        assert "live1" in watcher.executors()
        c.client.close()
        c.worker.stop()
        t_end = time.monotonic() + 10
        while time.monotonic() < t_end and "live1" in watcher.executors(timeout=0.5):
            time.sleep(0.1)
        assert "live1" not in watcher.executors(timeout=0.5)
    finally:
        watcher.close()
        c.world.close()


def test_plan_sigma_straddling_h_c_grasps_from_the_table(sigma_cell):
    """A plan's heights.sigma_m reaches select_primitive: a 13 mm cap whose range straddles h_c is
    grasped by primitive 2 from the table while lifting."""
    from fsg.primitives import select_primitive
    from fsg.schemas import PlanHeights

    cap = family_spec("metal_cap")
    body = place(sigma_cell.world, cap, x=-0.04, y=0.03)
    plan = truth_plan(sigma_cell.world, body, cap)
    h = plan.heights.predicted_m
    plan.heights = PlanHeights(predicted_m=h, measured_m=h, sigma_m=0.004)
    ev = sigma_cell.client.execute(plan, timeout=60)
    assert _states(ev) == FULL, [(e.state.value, e.reason) for e in ev]
    assert select_primitive(h, h, sigma_cell.config.hand.constants()).primitive == 1  # without sigma: primitive 1
    assert ev[3].primitive.id == 2 and ev[3].detail["close_while_lifting"] is True
    assert ev[3].primitive.close_height_m == pytest.approx(sigma_cell.config.hand.z1)
    assert "straddles h_c" in ev[3].primitive.reason


def test_plan_sigma_closes_a_bottle_of_uncertain_height_deeper(sigma_cell):
    """A bottle without a depth reading and sigma 10 mm closes 2 sigma deeper than without sigma."""
    from fsg.schemas import PlanHeights

    tall = family_spec("bottle")
    body = place(sigma_cell.world, tall, x=0.05, y=0.0)
    plan = truth_plan(sigma_cell.world, body, tall)
    h = plan.heights.predicted_m
    plan.heights = PlanHeights(predicted_m=h, measured_m=None, sigma_m=0.01)
    ev = sigma_cell.client.execute(plan, timeout=60)
    assert _states(ev) == FULL, [(e.state.value, e.reason) for e in ev]
    hand = sigma_cell.config.hand
    assert ev[3].primitive.close_height_m == pytest.approx(hand.z1 + h - 0.02 - hand.grip_depth, abs=1e-6)
    assert "sigma 10.0 mm" in ev[3].primitive.reason
