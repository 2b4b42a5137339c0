"""Contract of the UR RTDE adapter against a fake of the ur_rtde classes (no robot here)."""

from __future__ import annotations

import inspect
import math
import re
import threading
import time

import numpy as np
import pytest
from fsg_executor.adapters.base import MotionInterrupted, SafetyState, SafetyStop, TcpPose
from fsg_executor.adapters.ur_rtde import URRTDEAdapter
from fsg_executor.adapters.ur_rtde.ur_rtde_adapter import _matrix_from_rotvec, _rotvec_from_matrix

from .fake_rtde import FakeRobot, FakeRTDEControlInterface, FakeRTDEReceiveInterface

USED_CONTROL = ["setTcp", "moveL", "moveJ", "stopL", "getAsyncOperationProgress", "isConnected", "stopScript",
                "disconnect"]
USED_RECEIVE = ["getActualTCPPose", "isProtectiveStopped", "isEmergencyStopped", "isConnected", "disconnect"]


def _real_params(cls, name) -> list[list[str]]:
    """Parameter names of each overload of a pybind11 method, from its docstring."""
    doc = getattr(cls, name).__doc__ or ""
    sigs = re.findall(rf"{name}\(self: [^,)]+(?:, )?(.*?)\) ->", doc)
    return [[p.split(":")[0].strip() for p in s.split(", ") if p] for s in sigs]


def test_fake_matches_the_real_ur_rtde_signatures():
    rtde_control = pytest.importorskip("rtde_control")
    rtde_receive = pytest.importorskip("rtde_receive")
    for real, fake, names in ((rtde_control.RTDEControlInterface, FakeRTDEControlInterface, USED_CONTROL),
                              (rtde_receive.RTDEReceiveInterface, FakeRTDEReceiveInterface, USED_RECEIVE)):
        for name in names:
            assert hasattr(real, name), f"ur_rtde {real.__name__} has no {name}"
            fake_params = [p for p in inspect.signature(getattr(fake, name)).parameters if p != "self"]
            overloads = _real_params(real, name)
            assert fake_params in overloads, f"{name}: fake {fake_params} vs real {overloads}"


@pytest.fixture
def ur():
    robot = FakeRobot()
    a = URRTDEAdapter("192.0.2.10", control_factory=lambda h: FakeRTDEControlInterface(h, robot=robot),
                      receive_factory=lambda h: FakeRTDEReceiveInterface(h, robot=robot), gripper_settle_s=0.01,
                      poll_s=0.002)
    a.connect()
    a.robot = robot
    yield a
    a.disconnect()


def test_rotation_vector_round_trip():
    rng = np.random.default_rng(0)
    for _ in range(20):
        v = rng.normal(size=3)
        v *= rng.uniform(0.1, 3.1) / np.linalg.norm(v)
        assert np.allclose(_rotvec_from_matrix(_matrix_from_rotvec(v)), v, atol=1e-6)
    R = np.diag([1.0, -1.0, -1.0])  # 180 deg about x: tool pointing down
    assert np.allclose(_matrix_from_rotvec(_rotvec_from_matrix(R)), R, atol=1e-9)


def test_connect_sets_the_tcp_and_world_base_frames_round_trip(ur):
    assert ur.robot.tcp == [0.0, 0.0, ur.tcp_offset_z, 0.0, 0.0, 0.0]
    pose = TcpPose(0.05, -0.1, 0.2, 0.7)
    ur_pose = ur.to_base(pose)
    # World (0.05, -0.1) with the base at (-0.5, 0) turned by pi: base-frame x = -0.55, y = 0.1.
    assert ur_pose[:3] == pytest.approx([-0.55, 0.1, 0.2], abs=1e-9)
    back = ur.from_base(ur_pose)
    assert back.distance(pose) < 1e-9 and math.isclose(back.yaw, pose.yaw, abs_tol=1e-9)
    R = _matrix_from_rotvec(ur_pose[3:])
    assert np.allclose(R[:, 2], [0, 0, -1], atol=1e-9)  # the tool points down


def test_move_linear_uses_async_movel_and_reaches_the_pose(ur):
    target = TcpPose(0.0, 0.0, 0.25, 0.0)
    ur.move_linear(target, 0.25)
    moves = [c for c in ur.robot.calls if c[0] == "moveL"]
    assert moves and moves[-1][2] == 0.25 and moves[-1][4] is True
    assert ur.tcp_pose().distance(target) < 1e-6
    assert ur.motion_count == 1


def test_stop_from_another_thread_interrupts_with_stopL(ur):
    ur.robot.time_scale = 1.0  # a 0.5 m move at 0.25 m/s takes 2 s

    def stop_once_moving():  # stop mid-motion, however slowly this machine starts the move
        while not any(c[0] == "moveL" for c in ur.robot.calls):
            time.sleep(0.005)
        time.sleep(0.05)
        ur.stop()

    threading.Thread(target=stop_once_moving, daemon=True).start()
    t0 = time.monotonic()
    with pytest.raises(MotionInterrupted):
        ur.move_linear(TcpPose(0.0, 0.0, 0.25, 0.0), 0.25)
    assert time.monotonic() - t0 < 0.5
    assert any(c[0] == "stopL" for c in ur.robot.calls)
    with pytest.raises(MotionInterrupted):
        ur.gripper_open()
    ur.clear_stop()
    ur.gripper_open(0.04)


def test_protective_stop_is_detected(ur):
    ur.robot.time_scale = 1.0
    threading.Timer(0.05, lambda: setattr(ur.robot, "protective_stop", True)).start()
    with pytest.raises(SafetyStop):
        ur.move_linear(TcpPose(0.0, 0.0, 0.25, 0.0), 0.25)
    assert ur.safety_state() == SafetyState.PROTECTIVE_STOP
    with pytest.raises(SafetyStop):
        ur.move_linear(TcpPose(0.0, 0.0, 0.3, 0.0), 0.25)
    ur.robot.protective_stop = False
    ur.robot.emergency_stop = True
    assert ur.safety_state() == SafetyState.EMERGENCY_STOP


def test_home_gripper_and_bad_input(ur):
    ur.home()
    assert [c for c in ur.robot.calls if c[0] == "moveJ"][-1][1] == list(ur.home_q)
    ur.gripper_close(0.5)
    assert ur.gripper_state().closed and ur.gripper_state().pressure == 0.5
    with pytest.raises(Exception, match="pressure"):
        ur.gripper_close(1.5)
    with pytest.raises(Exception, match="speed"):
        ur.move_linear(TcpPose(0, 0, 0.3), 0.0)


def test_the_worker_sequence_runs_on_the_ur_adapter(ur):
    """The same job sequence as in simulation drives the UR adapter (no world checks: holding unknown)."""
    from fsg.primitives import select_primitive
    from fsg_executor.grasp_sequence import GraspTarget, MotionConfig, run_grasp
    states = []
    run_grasp(ur, GraspTarget(0.02, -0.03, 0.4, 0.05), select_primitive(0.004, 0.003), MotionConfig(hold_s=0.05),
              lambda s, **k: states.append(s.value))
    assert states == ["moving", "approaching", "closing", "lifting", "placing"]
    zs = [c[1][2] for c in ur.robot.calls if c[0] == "moveL"]
    assert min(zs) == pytest.approx(-0.004)  # primitive 1: fingertips to z1
