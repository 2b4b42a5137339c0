"""The PyBullet adapter alone: real UR5 kinematics, motion, stop between control steps, gripper."""

from __future__ import annotations

import threading
import time

import pytest
from fsg_executor.adapters.base import AdapterError, MotionInterrupted, SafetyState, TcpPose

from .helpers import family_spec, place


@pytest.fixture(scope="module")
def sim():
    from fsg.sim.scene import SimWorld
    from fsg_executor.adapters.sim import SimAdapter
    w = SimWorld(seed=0, sensor="ideal")
    a = SimAdapter(w)
    a.connect()
    yield a
    a.disconnect()
    w.close()


def test_ur5_urdf_is_patched_with_installed_meshes():
    from fsg.sim.ur5 import ur5_urdf_path
    text = ur5_urdf_path().read_text()
    assert "package://" not in text and "meshes/visual/base.dae" in text


def test_move_linear_reaches_top_down_poses_accurately(sim):
    for pose in (TcpPose(0.1, 0.1, 0.15, 0.5), TcpPose(-0.12, -0.1, 0.05, -1.2), TcpPose(0.0, 0.40, 0.25, 0.0)):
        sim.move_linear(pose, 0.5)
        got = sim.tcp_pose()
        assert got.distance(pose) < 0.002
        assert abs((got.yaw - pose.yaw + 1.5708) % 3.14159 - 1.5708) < 0.01  # yaw modulo pi
    assert sim.safety_state() == SafetyState.NORMAL


def test_linear_motion_speed_is_realistic(sim):
    sim.move_linear(TcpPose(0.0, -0.1, 0.25, 0.0), 0.5)
    t0 = sim.sim_time
    sim.move_linear(TcpPose(0.0, 0.1, 0.25, 0.0), 0.1)
    assert 2.0 <= sim.sim_time - t0 <= 3.0  # 0.2 m at 0.1 m/s plus acceleration and settling


def test_stop_interrupts_motion_between_control_steps(sim):
    sim.move_linear(TcpPose(0.0, -0.1, 0.25, 0.0), 0.5)
    sim.realtime = True
    try:
        threading.Timer(0.2, sim.stop).start()
        t0 = time.monotonic()
        with pytest.raises(MotionInterrupted):
            sim.move_linear(TcpPose(0.0, 0.1, 0.25, 0.0), 0.05)  # 4 s of motion
        assert time.monotonic() - t0 < 2.0  # of a 4 s motion: interrupted, with slack for a loaded CI machine
        with pytest.raises(MotionInterrupted):
            sim.wait(0.1)
    finally:
        sim.realtime = False
        sim.clear_stop()
    assert -0.1 < sim.tcp_pose().y < 0.1  # stopped on the way


def test_bad_commands_raise_clear_errors(sim):
    with pytest.raises(AdapterError, match="speed"):
        sim.move_linear(TcpPose(0, 0, 0.2), -1.0)
    with pytest.raises(AdapterError, match="pressure"):
        sim.gripper_close(0.0)
    with pytest.raises(AdapterError, match="reach"):
        sim.move_linear(TcpPose(1.5, 0.0, 0.2), 0.5)
    with pytest.raises(ValueError, match="finite"):
        TcpPose(float("nan"), 0, 0)


def test_soft_fingers_deform_against_the_table_with_bounded_force(sim):
    """Pressing the fingertips onto the table bends the spring joints, it does not stop the arm."""
    import pybullet as p
    g = sim.gripper
    sim.gripper_open(0.05)
    sim.move_linear(TcpPose(0.1, -0.1, 0.02, 0.0), 0.25)
    rest = [p.getJointState(g.body, j)[0] for j in g.bends]
    sim.move_linear(TcpPose(0.1, -0.1, -0.006, 0.0), 0.05)
    pressed = [p.getJointState(g.body, j)[0] for j in g.bends]
    assert max(abs(a - b) for a, b in zip(rest, pressed, strict=True)) > 0.05
    assert sim.safety_state() == SafetyState.NORMAL
    forces = [abs(p.getJointState(g.body, j)[3]) for j in g.slides]
    sim.gripper_close(0.5)
    forces = [abs(p.getJointState(g.body, j)[3]) for j in g.slides]
    assert max(forces) <= 0.5 * g.params.max_force + 1e-6
    sim.gripper_open()
    sim.move_linear(TcpPose(0.1, -0.1, 0.25, 0.0), 0.25)


def test_floating_hand_lifts_a_flat_object_with_primitive_1():
    from fsg.primitives import select_primitive
    from fsg.sim.scene import SimWorld
    from fsg_executor.adapters.sim import SimAdapter
    from fsg_executor.grasp_sequence import GraspTarget, MotionConfig, run_grasp
    with SimWorld(seed=0, sensor="ideal") as w:
        spec = family_spec("coin")
        b = place(w, spec, 0.0, 0.0)
        a = SimAdapter(w, arm="floating")
        a.connect()
        h = w.object_top_height(b)
        choice = select_primitive(h, h)
        assert choice.close_while_lifting
        run_grasp(a, GraspTarget(0.0, 0.0, 0.0, spec.dims[0] + 0.01), choice, MotionConfig(hold_s=0.5),
                  lambda *x, **k: None)
        assert w.is_in_basket(b)


def test_scoop_nails_pick_thin_coins_off_the_table():
    """Both test coins (1.5-1.6 mm thick, 5-8 g): the scoop nails, pressed on the
    table, slide under the rim (before the scoop nails about 40% of the coin labels failed)."""
    from fsg.primitives import select_primitive
    from fsg.sim.scene import SimWorld
    from fsg.sim.soft_gripper import SoftGripperParams
    from fsg_executor.adapters.sim import SimAdapter
    from fsg_executor.grasp_sequence import GraspTarget, MotionConfig, run_grasp
    P = SoftGripperParams()
    assert P.nail_angle > 0 and P.tip_inset() > P.nail_length * 0.5  # the nail tips lean inwards
    with SimWorld(seed=0, sensor="ideal") as w:
        a = SimAdapter(w, arm="floating")
        a.connect()
        for index in (0, 1):
            for yaw in (0.0, 0.4):
                w.remove_all()
                spec = family_spec("coin", index=index)
                b = place(w, spec, 0.05, -0.05)
                h = w.object_top_height(b)
                run_grasp(a, GraspTarget(0.05, -0.05, yaw, spec.dims[0] + 0.016), select_primitive(h, h),
                          MotionConfig(hold_s=0.5), lambda *x, **k: None)
                assert w.is_in_basket(b), (spec.shape_id, yaw)
                a.gripper_open()


def _thin_object_trials(adapter, world, families, yaws=(0.0, 0.5)):
    """Scoop each family's test object (index 0) across its short side; (shape, yaw) -> outcome."""
    import math

    from fsg.primitives import select_primitive
    from fsg_executor.grasp_sequence import GraspFailed, GraspTarget, MotionConfig, run_grasp
    out = {}
    for family in families:
        for yaw in yaws:
            world.remove_all()
            spec = family_spec(family)
            b = place(world, spec, 0.05, -0.05, yaw=yaw)
            h = world.object_top_height(b)
            try:  # the closing axis along the object's short (y) side
                run_grasp(adapter, GraspTarget(0.05, -0.05, yaw + math.pi / 2, spec.dims[1] + 0.016),
                          select_primitive(h, h), MotionConfig(hold_s=0.5), lambda *x, **k: None)
                out[(spec.shape_id, yaw)] = "placed"
            except GraspFailed as exc:
                out[(spec.shape_id, yaw)] = str(exc)
            adapter.gripper_open()
    return out


def test_thin_cards_sheets_and_keys_are_scooped_and_let_go():
    """0.5-2 mm objects: the 1 mm nails slide under the rim and the objects fall off them over the
    basket. Measured when this was written: the session-2 hand (2 mm nails, 1 physics substep)
    failed the sheet at yaw 0.5 ("not lifted"); the 1 mm nails without the substeps left the sheet
    and the key on a fingertip after the release ("not in the basket")."""
    from fsg.sim.scene import SimWorld
    from fsg_executor.adapters.sim import SimAdapter
    with SimWorld(seed=0, sensor="ideal") as w:
        a = SimAdapter(w, arm="floating")
        a.connect()
        assert w.substeps == 2
        outcome = _thin_object_trials(a, w, ("card", "sheet", "key"))
    assert all(v == "placed" for v in outcome.values()), outcome


def test_world_substeps_are_validated_and_survive_a_reset():
    import pybullet as p
    from fsg.sim.scene import SimWorld
    with SimWorld(seed=0, sensor="ideal", substeps=3) as w:
        assert p.getPhysicsEngineParameters(physicsClientId=w.client)["numSubSteps"] == 3
        w.reset()
        assert w.substeps == 3
        assert p.getPhysicsEngineParameters(physicsClientId=w.client)["numSubSteps"] == 3
        with pytest.raises(ValueError, match="substeps"):
            w.set_substeps(0)
    from fsg_executor.adapters.sim import SimAdapter
    with pytest.raises(ValueError, match="physics_substeps"):
        SimAdapter(None, physics_substeps=0)


def test_primitive_1_closes_at_the_flat_pressure_primitive_2_at_the_normal_one():
    """The squeeze pressure of each primitive comes from the motion config (hand settings)."""
    from fsg.primitives import select_primitive
    from fsg.schemas import JobState
    from fsg.sim.scene import SimWorld
    from fsg_executor.adapters.sim import SimAdapter
    from fsg_executor.config import ExecutorConfig
    from fsg_executor.grasp_sequence import GraspTarget, run_grasp

    cfg = ExecutorConfig(hand={"pressure": 0.9, "flat_pressure": 0.5})
    assert (cfg.hand.pressure, cfg.hand.flat_pressure) == (0.9, 0.5)
    with SimWorld(seed=0, sensor="ideal") as w:
        a = SimAdapter(w, arm="floating")
        a.connect()
        seen = {}
        for family in ("coin", "box"):
            w.remove_all()
            spec = family_spec(family)
            b = place(w, spec, 0.0, 0.0, yaw=0.0)
            h = w.object_top_height(b)
            choice = select_primitive(h, h)

            def report(state, detail=None, family=family):
                if state == JobState.LIFTING:
                    seen[family] = a.gripper_state().pressure

            run_grasp(a, GraspTarget(0.0, 0.0, 0.0, min(spec.dims[0], spec.dims[1]) + 0.016), choice,
                      cfg.motion, report, cfg.hand.pressure, cfg.hand.flat_pressure)
    assert seen == {"coin": 0.5, "box": 0.9}
