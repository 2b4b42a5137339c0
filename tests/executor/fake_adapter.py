"""A fake robot behind the real `RobotAdapter` interface, for worker tests without PyBullet.

Kinematic: a motion takes `motion_s` seconds (interruptible) and ends exactly at its target; the
"world" is two switches: `holds` (a closed hand holds the object) and `placed` (the released
object lies in the basket). `protective_stop()` trips the safety system. World frame, metres,
radians, as RobotAdapter. Checked against the interface by test_adapter_contract.py, as the UR
adapter's fake of ur_rtde is checked against the real bindings.
"""

from __future__ import annotations

import threading

from fsg_executor.adapters import base
from fsg_executor.adapters.base import AdapterError, GripperState, MotionInterrupted, SafetyState, TcpPose

HOME = TcpPose(0.0, -0.30, 0.40, 0.0)
MAX_OPENING = 0.11  # m, the soft gripper's gap


class FakeAdapter(base.RobotAdapter):
    name = "fake"

    def __init__(self, holds: bool = True, placed: bool = True, motion_s: float = 0.0):
        super().__init__()
        self.holds, self.placed, self.motion_s = holds, placed, motion_s
        self.calls: list[tuple] = []  # (method, args) of every motion, in order
        self._connected = False
        self._pose = HOME
        self._gripper = GripperState(MAX_OPENING, 0.0, False, False)
        self._released = False
        self._safety = SafetyState.DISCONNECTED
        self._stop = threading.Event()

    # ------------------------------------------------------------------ lifecycle
    def connect(self) -> None:
        if not self._connected:
            self._connected, self._safety = True, SafetyState.NORMAL

    def disconnect(self) -> None:
        self._stop.set()
        self._connected, self._safety = False, SafetyState.DISCONNECTED

    @property
    def is_connected(self) -> bool:
        return self._connected

    # ------------------------------------------------------------------ motion
    def _motion(self, name: str, *args) -> None:
        if not self._connected:
            raise AdapterError("fake robot: not connected")
        if self._safety == SafetyState.PROTECTIVE_STOP:
            raise base.SafetyStop("fake robot: protective stop")
        if self._stop.is_set() or self._stop.wait(self.motion_s):
            raise MotionInterrupted("fake robot: stopped")
        self.motion_count += 1
        self.calls.append((name, args))

    def home(self, speed: float | None = None) -> None:
        self._motion("home", speed)
        self._pose = HOME
        self._open(None)

    def move_linear(self, pose: TcpPose, speed: float) -> None:
        if not speed > 0:
            raise AdapterError(f"speed must be > 0 m/s, got {speed}")
        self._motion("move_linear", pose, speed)
        self._pose = pose

    def _open(self, width: float | None) -> None:
        opening = MAX_OPENING if width is None else min(MAX_OPENING, width + 0.02)
        self._released = self._released or self._gripper.closed
        self._gripper = GripperState(opening, 0.0, False, False)

    def gripper_open(self, width: float | None = None) -> None:
        self._motion("gripper_open", width)
        self._open(width)

    def gripper_close(self, pressure: float = 1.0, wait: bool = True) -> None:
        if not 0 < pressure <= 1:
            raise AdapterError(f"pressure must be in (0, 1], got {pressure}")
        self._motion("gripper_close", pressure, wait)
        self._released = False
        self._gripper = GripperState(0.0 if not self.holds else 0.03, pressure, True, self.holds)

    def wait(self, seconds: float) -> None:
        """No time passes (no world to settle); interruptible like every motion."""
        if self._stop.is_set():
            raise MotionInterrupted("fake robot: stopped")

    # ------------------------------------------------------------------ state
    def tcp_pose(self) -> TcpPose:
        return self._pose

    def gripper_state(self) -> GripperState:
        return self._gripper

    def safety_state(self) -> SafetyState:
        return self._safety

    def protective_stop(self) -> None:
        self._safety = SafetyState.PROTECTIVE_STOP

    # ------------------------------------------------------------------ stop
    def stop(self) -> None:
        self._stop.set()

    def clear_stop(self) -> None:
        self._stop.clear()
        if self._safety == SafetyState.PROTECTIVE_STOP:
            self._safety = SafetyState.NORMAL

    # ------------------------------------------------------------------ checks
    def object_placed(self) -> bool | None:
        return self._released and self.placed
