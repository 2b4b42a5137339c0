"""The robot adapter interface (in the style of LeRobot's `Robot`): one abstract class that the
executor drives, with a PyBullet implementation (`sim.SimAdapter`) and a UR RTDE one
(`ur_rtde.URRTDEAdapter`).

Frames and units: poses are TCP poses in the cell's world frame (README "Conventions": z up, metres, table
top z = 0). The TCP is the midpoint between the fingertips of the open hand; grasps are executed
top-down (perpendicular to the table, paper Sec. III-A), so a pose is (x, y, z, yaw): the tool
points straight down and yaw (rad) is the direction of the closing axis about world z. Speeds in
m/s, widths in metres, pressure a fraction 0..1 of the hand's maximum.

Threading contract: one thread (the worker's) calls the motion methods; `stop()` and
`safety_state()` may be called from any thread. `stop()` interrupts the current motion between
control steps: the blocked call raises `MotionInterrupted`; further motion raises too until
`clear_stop()`.

A camera and a simulated world are not part of this interface: an adapter that has them also
implements the small protocols of fsg_executor.capabilities (`Camera`, `SimControl`), and the
worker offers their Zenoh services only then (docs/architecture.md).
"""

from __future__ import annotations

import abc
import enum
import math
from dataclasses import dataclass


class AdapterError(RuntimeError):
    """The robot cannot do what was asked (not connected, unreachable pose, driver error)."""


class MotionInterrupted(AdapterError):
    """A motion was interrupted by `stop()` (cancel, stop command, shutdown)."""


class SafetyStop(AdapterError):
    """The robot entered a protective / emergency stop; no motion until it is cleared."""


class SafetyState(str, enum.Enum):
    NORMAL = "normal"
    PROTECTIVE_STOP = "protective_stop"
    EMERGENCY_STOP = "emergency_stop"
    FAULT = "fault"
    DISCONNECTED = "disconnected"


@dataclass(frozen=True)
class TcpPose:
    """Top-down TCP pose in the world frame: position (m), yaw of the closing axis about z (rad)."""

    x: float
    y: float
    z: float
    yaw: float = 0.0

    def __post_init__(self):
        for name in ("x", "y", "z", "yaw"):
            if not math.isfinite(getattr(self, name)):
                raise ValueError(f"TcpPose.{name} must be finite, got {getattr(self, name)!r}")

    def with_z(self, z: float) -> TcpPose:
        return TcpPose(self.x, self.y, float(z), self.yaw)

    def distance(self, other: TcpPose) -> float:
        return math.dist((self.x, self.y, self.z), (other.x, other.y, other.z))


@dataclass(frozen=True)
class GripperState:
    """opening: pad gap (m) now; pressure: commanded 0..1; closed: a close is commanded;
    holding: an object is held (True / False), None when the hand cannot tell."""

    opening: float
    pressure: float
    closed: bool
    holding: bool | None = None


class RobotAdapter(abc.ABC):
    """What the executor needs from a robot with a soft two-finger hand.

    Lifecycle: `connect()` -> motions -> `disconnect()`; `connect` is idempotent. Every motion
    method blocks until the motion is complete, raises `MotionInterrupted` after `stop()`, and
    `SafetyStop` when the robot's safety system stops it. `motion_count` counts commanded
    motions (arm and hand), so a caller can prove that a rejected plan never moved the arm.
    """

    name: str = "abstract"

    def __init__(self):
        self.motion_count = 0

    # ------------------------------------------------------------------ lifecycle
    @abc.abstractmethod
    def connect(self) -> None:
        """Open the connection to the robot / build the world. Idempotent."""

    @abc.abstractmethod
    def disconnect(self) -> None:
        """Stop any motion and release the robot. Idempotent."""

    @property
    @abc.abstractmethod
    def is_connected(self) -> bool: ...

    # ------------------------------------------------------------------ motion
    @abc.abstractmethod
    def home(self, speed: float | None = None) -> None:
        """Move to the home pose (arm out of the overhead camera's view), hand open."""

    @abc.abstractmethod
    def move_linear(self, pose: TcpPose, speed: float) -> None:
        """Straight-line TCP motion to `pose` at `speed` (m/s); returns when reached."""

    @abc.abstractmethod
    def gripper_open(self, width: float | None = None) -> None:
        """Release; pre-shape the opening to `width` (m) plus the hand's margin (None: fully)."""

    @abc.abstractmethod
    def gripper_close(self, pressure: float = 1.0, wait: bool = True) -> None:
        """Close with a pressure command 0..1 (bounded squeeze force). `wait=False` returns at
        once so that the arm can move while the fingers close (primitive 1)."""

    @abc.abstractmethod
    def wait(self, seconds: float) -> None:
        """Dwell for `seconds` (simulated time in simulation); interruptible by `stop()`."""

    # ------------------------------------------------------------------ state
    @abc.abstractmethod
    def tcp_pose(self) -> TcpPose: ...

    @abc.abstractmethod
    def gripper_state(self) -> GripperState: ...

    @abc.abstractmethod
    def safety_state(self) -> SafetyState: ...

    # ------------------------------------------------------------------ stop
    @abc.abstractmethod
    def stop(self) -> None:
        """Interrupt the current motion between control steps (thread-safe)."""

    @abc.abstractmethod
    def clear_stop(self) -> None:
        """Allow motion again after `stop()`."""

    # ------------------------------------------------------------------ optional checks
    def object_held(self, min_height: float) -> bool | None:
        """Whether an object is held at least `min_height` m above the table (None: unknown;
        simulation answers from the world, a real hand from its gripper state)."""
        return self.gripper_state().holding

    def object_placed(self) -> bool | None:
        """Whether the last released object lies in the basket (None: cannot tell)."""
        return None

