"""The RobotAdapter contract (fsg_executor.adapters.base), held by every adapter: the same
signatures as the interface, and the same behaviour of the fake robot (fake_adapter.py) and the
UR adapter on its fake of ur_rtde. The simulation's own tests cover SimAdapter's behaviour."""

from __future__ import annotations

import inspect

import pytest
from fsg_executor.adapters.base import MotionInterrupted, RobotAdapter, TcpPose

from .fake_adapter import FakeAdapter
from .fake_rtde import FakeRobot, FakeRTDEControlInterface, FakeRTDEReceiveInterface


def _adapter_classes():
    from fsg_executor.adapters.ur_rtde import URRTDEAdapter

    classes = [FakeAdapter, URRTDEAdapter]
    try:
        from fsg_executor.adapters.sim import SimAdapter

        classes.append(SimAdapter)
    except ImportError:  # no pybullet
        pass
    return classes


def _interface_members():
    return [n for n, m in inspect.getmembers(RobotAdapter) if not n.startswith("_") and callable(m)]


@pytest.mark.parametrize("cls", _adapter_classes(), ids=lambda c: c.__name__)
def test_every_adapter_implements_the_interface_with_its_signatures(cls):
    assert issubclass(cls, RobotAdapter) and not inspect.isabstract(cls)
    for name in _interface_members():
        want = list(inspect.signature(getattr(RobotAdapter, name)).parameters)
        got = list(inspect.signature(getattr(cls, name)).parameters)
        assert got == want, f"{cls.__name__}.{name}{got} differs from RobotAdapter.{name}{want}"


@pytest.fixture(params=["fake", "ur-rtde"])
def adapter(request):
    if request.param == "fake":
        a = FakeAdapter()
    else:
        from fsg_executor.adapters.ur_rtde import URRTDEAdapter

        robot = FakeRobot()
        a = URRTDEAdapter("192.0.2.10", control_factory=lambda h: FakeRTDEControlInterface(h, robot=robot),
                          receive_factory=lambda h: FakeRTDEReceiveInterface(h, robot=robot),
                          gripper_settle_s=0.01, poll_s=0.002)
    a.connect()
    a.connect()  # idempotent
    yield a
    a.disconnect()
    a.disconnect()  # idempotent


def test_motions_reach_their_target_and_are_counted(adapter):
    assert adapter.is_connected and adapter.safety_state().value == "normal"
    n = adapter.motion_count
    adapter.home()
    target = TcpPose(0.05, -0.02, 0.25, 0.4)
    adapter.move_linear(target, 0.25)
    assert adapter.tcp_pose().distance(target) < 1e-3
    adapter.gripper_open(0.05)
    assert not adapter.gripper_state().closed
    adapter.gripper_close(0.5)
    assert adapter.gripper_state().closed and adapter.gripper_state().pressure == 0.5
    adapter.wait(0.01)
    assert adapter.motion_count >= n + 4


def test_stop_interrupts_every_motion_until_clear_stop(adapter):
    adapter.stop()
    with pytest.raises(MotionInterrupted):
        adapter.move_linear(TcpPose(0.0, 0.0, 0.3, 0.0), 0.25)
    with pytest.raises(MotionInterrupted):
        adapter.gripper_open()
    adapter.clear_stop()
    adapter.move_linear(TcpPose(0.0, 0.0, 0.3, 0.0), 0.25)


def test_bad_speed_and_pressure_are_refused(adapter):
    with pytest.raises(Exception, match="speed"):
        adapter.move_linear(TcpPose(0, 0, 0.3), 0.0)
    with pytest.raises(Exception, match="pressure"):
        adapter.gripper_close(1.5)


def test_neither_robot_offers_the_simulation_capabilities(adapter):
    from fsg_executor.capabilities import Camera, SimControl

    assert not isinstance(adapter, Camera) and not isinstance(adapter, SimControl)
