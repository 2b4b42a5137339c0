"""UR RTDE adapter: the same `RobotAdapter` on a real UR (CB3 / e-Series) or URSim through the
`ur_rtde` package (RTDEControlInterface / RTDEReceiveInterface), with a gripper driver beside it.

Frames: plans and `TcpPose` are in the cell's world frame; the robot speaks its controller's
"Base" frame ([x, y, z, rx, ry, rz], metres and a rotation vector). `base_xyz` is the position of
that frame in the world and `base_yaw` its rotation about world z. Note: the controller's Base
frame is the ROS `base_link` turned by pi about z, so a UR whose ROS base_link faces world +x
(the cell layout) has base_yaw = pi (the default). The TCP (fingertips of the soft hand) is set
on the controller with `setTcp([0, 0, tcp_offset_z, 0, 0, 0])` at connect.

Motion: `moveL(pose, speed, acceleration, asynchronous=True)`, then polled every `poll_s`:
`getAsyncOperationProgress() < 0` means done; a `stop()` (from any thread: it only sets a flag)
makes the polling thread call `stopL` and raise `MotionInterrupted`; `isProtectiveStopped()` /
`isEmergencyStopped()` raise `SafetyStop`. ur_rtde's interfaces are used from one thread only.
"""

from __future__ import annotations

import abc
import importlib
import math
import threading
import time
from collections.abc import Callable

import numpy as np

from ..base import (
    AdapterError,
    GripperState,
    MotionInterrupted,
    RobotAdapter,
    SafetyState,
    SafetyStop,
    TcpPose,
)

# Home joints (rad) of the cell's UR5: arm raised behind the base, out of the camera's view.
HOME_Q = (3.1, -1.2, 0.3, -0.7, -1.5708, 0.0)
# The adapter's own box of TCP targets (world frame, m): ((x_min, x_max), (y_min, y_max), (z_min,
# z_max)), wider than the executor's workspace (it holds the basket and the transfer heights); a
# second line behind the executor's plan checks: a moveL outside it is refused before it is sent.
TCP_LIMITS = ((-0.45, 0.45), (-0.45, 0.65), (-0.03, 0.70))


class GripperDriver(abc.ABC):
    """The hand beside the arm (pneumatic soft gripper valve, Robotiq, ...). Widths in m,
    pressure 0..1 of the hand's maximum; `state()` reports what the hand can sense."""

    @abc.abstractmethod
    def connect(self) -> None: ...

    @abc.abstractmethod
    def disconnect(self) -> None: ...

    @abc.abstractmethod
    def open(self, width: float | None) -> None: ...

    @abc.abstractmethod
    def close(self, pressure: float) -> None: ...

    @abc.abstractmethod
    def state(self) -> GripperState: ...


class NoGripper(GripperDriver):
    """No hand attached (dry runs of the arm): commands are remembered, holding is unknown."""

    def __init__(self):
        self._pressure, self._closed = 0.0, False

    def connect(self) -> None:
        pass

    def disconnect(self) -> None:
        pass

    def open(self, width: float | None) -> None:
        self._pressure, self._closed = 0.0, False

    def close(self, pressure: float) -> None:
        self._pressure, self._closed = pressure, True

    def state(self) -> GripperState:
        return GripperState(opening=0.0, pressure=self._pressure, closed=self._closed, holding=None)


def load_gripper_driver(spec: str) -> GripperDriver:
    """'none' -> NoGripper; 'package.module:ClassName' -> that class, constructed without arguments."""
    if not spec or spec == "none":
        return NoGripper()
    mod, _, cls = spec.partition(":")
    if not cls:
        raise ValueError(f"gripper driver {spec!r} must be 'module:Class' or 'none'")
    return getattr(importlib.import_module(mod), cls)()


def _rotvec_from_matrix(R: np.ndarray) -> list[float]:
    """Axis-angle vector (rad) of a rotation matrix (UR's rx, ry, rz)."""
    c = max(-1.0, min(1.0, (np.trace(R) - 1.0) / 2.0))
    angle = math.acos(c)
    if angle < 1e-9:
        return [0.0, 0.0, 0.0]
    if math.pi - angle < 1e-6:  # 180 deg: axis from the diagonal
        axis = np.sqrt(np.maximum((np.diag(R) + 1.0) / 2.0, 0.0))
        i = int(np.argmax(axis))
        for j in range(3):
            if j != i:
                axis[j] = math.copysign(axis[j], R[i, j] + R[j, i])
        return (axis / np.linalg.norm(axis) * angle).tolist()
    axis = np.array([R[2, 1] - R[1, 2], R[0, 2] - R[2, 0], R[1, 0] - R[0, 1]]) / (2 * math.sin(angle))
    return (axis * angle).tolist()


def _matrix_from_rotvec(v) -> np.ndarray:
    v = np.asarray(v, float)
    angle = float(np.linalg.norm(v))
    if angle < 1e-12:
        return np.eye(3)
    k = v / angle
    K = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
    return np.eye(3) + math.sin(angle) * K + (1 - math.cos(angle)) * K @ K


class URRTDEAdapter(RobotAdapter):
    """host: robot / URSim address. control_factory / receive_factory build the two ur_rtde
    interfaces from the host (default: rtde_control.RTDEControlInterface and
    rtde_receive.RTDEReceiveInterface)."""

    name = "ur-rtde"

    def __init__(self, host: str, *, base_xyz=(-0.50, 0.0, 0.0), base_yaw: float = math.pi,
                 tcp_offset_z: float = 0.121, acceleration: float = 0.5, gripper: GripperDriver | None = None,
                 home_q=HOME_Q, home_speed: float = 0.5, poll_s: float = 0.008, reach_tol: float = 0.002,
                 gripper_settle_s: float = 0.6, tcp_limits=TCP_LIMITS,
                 control_factory: Callable | None = None, receive_factory: Callable | None = None):
        super().__init__()
        self.host = host
        self.base_xyz = np.asarray(base_xyz, float)
        self.base_yaw = float(base_yaw)
        self.tcp_offset_z = float(tcp_offset_z)
        self.acceleration = float(acceleration)
        self.gripper = gripper or NoGripper()
        self.home_q = list(home_q)
        self.home_speed = home_speed
        self.poll_s = poll_s
        self.reach_tol = reach_tol
        self.gripper_settle_s = gripper_settle_s
        self.tcp_limits = tuple((float(lo), float(hi)) for lo, hi in tcp_limits)
        self._control_factory = control_factory
        self._receive_factory = receive_factory
        self.rtde_c = None
        self.rtde_r = None
        self._stop = threading.Event()
        c, s = math.cos(self.base_yaw), math.sin(self.base_yaw)
        self._R_wb = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])  # base axes in the world

    # ------------------------------------------------------------------ lifecycle
    def connect(self) -> None:
        if self.rtde_c is not None:
            return
        cf, rf = self._control_factory, self._receive_factory
        if cf is None or rf is None:
            try:
                import rtde_control
                import rtde_receive
            except ImportError as exc:  # pragma: no cover - depends on the ur extra
                raise AdapterError("ur_rtde is not installed (pip install 'fsg-cell[ur]')") from exc
            cf = cf or rtde_control.RTDEControlInterface
            rf = rf or rtde_receive.RTDEReceiveInterface
        try:
            self.rtde_r = rf(self.host)
            self.rtde_c = cf(self.host)
        except Exception as exc:  # noqa: BLE001 - ur_rtde raises RuntimeError on connection failure
            self.rtde_c = self.rtde_r = None
            raise AdapterError(f"cannot connect to the UR at {self.host}: {exc}") from exc
        self.rtde_c.setTcp([0.0, 0.0, self.tcp_offset_z, 0.0, 0.0, 0.0])
        self.gripper.connect()

    def disconnect(self) -> None:
        if self.rtde_c is None:
            return
        try:
            self.rtde_c.stopL(2.0, False)
            self.rtde_c.stopScript()
        except Exception:  # noqa: BLE001 - best effort while closing
            pass
        for itf in (self.rtde_c, self.rtde_r):
            try:
                itf.disconnect()
            except Exception:  # noqa: BLE001
                pass
        self.gripper.disconnect()
        self.rtde_c = self.rtde_r = None

    @property
    def is_connected(self) -> bool:
        return self.rtde_c is not None and bool(self.rtde_c.isConnected()) and bool(self.rtde_r.isConnected())

    # ------------------------------------------------------------------ frames
    def to_base(self, pose: TcpPose) -> list[float]:
        """World TCP pose -> UR Base-frame [x, y, z, rx, ry, rz] (tool pointing down)."""
        p_b = self._R_wb.T @ (np.array([pose.x, pose.y, pose.z]) - self.base_xyz)
        yaw = pose.yaw - self.base_yaw
        c, s = math.cos(yaw), math.sin(yaw)
        R = np.array([[c, s, 0.0], [s, -c, 0.0], [0.0, 0.0, -1.0]])
        return [*p_b.tolist(), *_rotvec_from_matrix(R)]

    def from_base(self, ur_pose) -> TcpPose:
        p_w = self._R_wb @ np.asarray(ur_pose[:3], float) + self.base_xyz
        R = self._R_wb @ _matrix_from_rotvec(ur_pose[3:6])
        return TcpPose(float(p_w[0]), float(p_w[1]), float(p_w[2]), math.atan2(R[1, 0], R[0, 0]))

    # ------------------------------------------------------------------ motion
    def _need(self) -> None:
        if self.rtde_c is None:
            raise AdapterError("UR adapter is not connected (call connect())")
        st = self.safety_state()
        if st in (SafetyState.PROTECTIVE_STOP, SafetyState.EMERGENCY_STOP):
            raise SafetyStop(f"robot in {st.value}")
        if self._stop.is_set():
            raise MotionInterrupted("motion stopped")

    def _follow(self, what: str) -> None:
        """Poll an asynchronous move until done; stopL on stop(), SafetyStop on a protective stop."""
        while True:
            if self._stop.is_set():
                self.rtde_c.stopL(2.0, False)
                raise MotionInterrupted(f"{what} stopped")
            if self.rtde_r.isEmergencyStopped():
                raise SafetyStop("emergency stop")
            if self.rtde_r.isProtectiveStopped():
                raise SafetyStop(f"protective stop during {what}")
            if self.rtde_c.getAsyncOperationProgress() < 0:
                return
            time.sleep(self.poll_s)

    def move_linear(self, pose: TcpPose, speed: float) -> None:
        if not (math.isfinite(speed) and 0 < speed <= 3.0):
            raise AdapterError(f"speed must be in (0, 3] m/s, got {speed}")
        for axis, v, (lo, hi) in zip("xyz", (pose.x, pose.y, pose.z), self.tcp_limits):
            if not lo <= v <= hi:
                raise AdapterError(f"moveL target {axis} = {v:.3f} m outside the UR adapter's limits "
                                   f"[{lo:.3f}, {hi:.3f}] (FSG_EXECUTOR_UR__LIMIT_{axis.upper()}_MIN/_MAX)")
        self._need()
        self.motion_count += 1
        target = self.to_base(pose)
        if not self.rtde_c.moveL(target, speed, self.acceleration, True):
            raise AdapterError(f"moveL to {np.round(target, 4).tolist()} was refused by the controller")
        self._follow("moveL")
        reached = self.tcp_pose()
        if reached.distance(pose) > self.reach_tol:
            raise AdapterError(f"moveL ended {reached.distance(pose) * 1000:.1f} mm from the target")

    def home(self, speed: float | None = None) -> None:
        self._need()
        self.motion_count += 1
        if not self.rtde_c.moveJ(self.home_q, speed or self.home_speed, 1.0, True):
            raise AdapterError("moveJ home was refused by the controller")
        self._follow("moveJ home")

    def gripper_open(self, width: float | None = None) -> None:
        self._need()
        self.motion_count += 1
        self.gripper.open(width)
        self.wait(self.gripper_settle_s)

    def gripper_close(self, pressure: float = 1.0, wait: bool = True) -> None:
        if not (math.isfinite(pressure) and 0 < pressure <= 1):
            raise AdapterError(f"pressure must be in (0, 1], got {pressure}")
        self._need()
        self.motion_count += 1
        self.gripper.close(pressure)
        if wait:
            self.wait(self.gripper_settle_s)

    def wait(self, seconds: float) -> None:
        t_end = time.monotonic() + max(0.0, seconds)
        while time.monotonic() < t_end:
            if self._stop.is_set():
                raise MotionInterrupted("wait stopped")
            time.sleep(min(self.poll_s, max(0.0, t_end - time.monotonic())))

    # ------------------------------------------------------------------ state
    def tcp_pose(self) -> TcpPose:
        if self.rtde_r is None:
            raise AdapterError("UR adapter is not connected")
        return self.from_base(self.rtde_r.getActualTCPPose())

    def gripper_state(self) -> GripperState:
        return self.gripper.state()

    def safety_state(self) -> SafetyState:
        if self.rtde_r is None or not self.rtde_r.isConnected():
            return SafetyState.DISCONNECTED
        if self.rtde_r.isEmergencyStopped():
            return SafetyState.EMERGENCY_STOP
        if self.rtde_r.isProtectiveStopped():
            return SafetyState.PROTECTIVE_STOP
        return SafetyState.NORMAL

    def stop(self) -> None:
        """Thread-safe: the polling thread sees the flag within `poll_s` and calls stopL."""
        self._stop.set()

    def clear_stop(self) -> None:
        self._stop.clear()
