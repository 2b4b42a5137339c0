"""PyBullet robot adapter: the UR5 with the soft gripper in the simulated cell (`fsg.sim`).

The only module of the services that touches pybullet (through `fsg.sim`). The arm is driven by
joint position control at the UR5's joint limits; a Cartesian linear motion is a trapezoidal
TCP profile, solved by IK every control tick (120 Hz) and stepped in the same world as the
objects (240 Hz physics). `arm="floating"` replaces the arm by a constraint that carries the
gripper (hand-only validation runs).

Success is judged by the world: `object_held` reads the target object's lowest point above the
table, `object_placed` asks `SimWorld.is_in_basket`. The target is the object nearest to the
grasp position given to `begin_job` (world_checks.py: the SimControl side; motion_profile.py: the
motion maths).

Thread safety: all world access holds `self.lock` (an RLock); motions take it per control tick,
so a camera capture can interleave between ticks. `stop()` only sets an event.
"""

from __future__ import annotations

import math
import threading
import time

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
from .motion_profile import _closest_yaw, _down_quat, trapezoid
from .world_checks import SimWorldChecks

PHYSICS_HZ = 240
TICK_STEPS = 2  # physics steps per control tick (120 Hz control)
READY_REST_Q = (0.0, -1.57, 1.57, -1.57, -1.57, 0.0)
READY_TCP = (0.0, 0.0, 0.30)


class SimAdapter(SimWorldChecks, RobotAdapter):
    """UR5 + soft gripper in a `fsg.sim.scene.SimWorld` (built here unless one is given).

    world: an existing SimWorld (its objects and camera are used); seed / sensor: for a new one;
    arm: "ur5" or "floating"; camera_id: id of the served camera; accel: TCP acceleration (m/s^2);
    physics_substeps: solver substeps per 1/240 s physics step, set on the world at connect (2:
    the thin nails and 1 mm cards need it; with 1 they pass into each other, docs/executor.md);
    objects: user ObjectSpecs (fsg.sim.user_objects) the sim reset drops by name (`user_objects`);
    owns_world: close the world on disconnect (default: only a world built here).
    Besides RobotAdapter it offers fsg_executor.capabilities.Camera and SimControl.
    """

    name = "sim"

    def __init__(self, world=None, *, seed: int = 0, sensor: str = "fuzzy", arm: str = "ur5",
                 camera_id: str = "sim0", accel: float = 1.0, gripper_params=None,
                 realtime: bool = False, physics_substeps: int = 2, objects=(), owns_world: bool | None = None):
        super().__init__()
        if arm not in ("ur5", "floating"):
            raise ValueError(f"arm must be 'ur5' or 'floating', got {arm!r}")
        self.world = world
        self._own_world = world is None if owns_world is None else owns_world
        self._seed, self._sensor, self.arm_kind = seed, sensor, arm
        self._camera_id = camera_id
        self.accel = accel
        self.realtime = realtime
        from fsg.sim.scene import check_substeps
        self.physics_substeps = check_substeps(physics_substeps, "physics_substeps")
        self._gripper_params = gripper_params
        self.user_objects = {s.family: s for s in objects}
        self.lock = threading.RLock()
        self._stop = threading.Event()
        self.arm = None
        self.gripper = None
        self._ready_q = None
        self._at_home = False
        self._palm_pose = None  # floating: (position, quaternion)
        self._target = None
        self._safety = SafetyState.DISCONNECTED
        self.sim_time = 0.0
        self._tick_count = 0

    # ------------------------------------------------------------------ lifecycle
    def connect(self) -> None:
        with self.lock:
            if self.gripper is not None:
                return
            import pybullet as p
            from fsg.sim.soft_gripper import SoftGripper, SoftGripperParams
            from fsg.sim.ur5 import CAMERA_CLEAR_Q, UR5
            self._p = p
            if self.world is None:
                from fsg.sim.scene import SimWorld
                self.world = SimWorld(seed=self._seed, sensor=self._sensor)
            self.world.set_substeps(self.physics_substeps)
            c = self.world.client
            params = self._gripper_params or SoftGripperParams()
            if self.arm_kind == "ur5":
                self.arm = UR5(c, q0=READY_REST_Q)
                for link in (-1, 0, 1):  # the base stands on the table
                    p.setCollisionFilterPair(self.arm.body, self.world.table_id, link, -1, 0, physicsClientId=c)
                ready = self.arm.ik(self._tool_position(TcpPose(*READY_TCP), params.tcp_offset), _down_quat(0.0),
                                    rest=READY_REST_Q)
                self._ready_q = ready.q
                self.arm.reset(self._ready_q)
                self.gripper = SoftGripper(c, params)
                self.gripper.mount(self.arm.body, self.arm.tool_link)
                self._home_q = np.array(CAMERA_CLEAR_Q)
                self.arm.reset(self._home_q)
                self._at_home = True
            else:
                self.gripper = SoftGripper(c, params)
                pos = self._tool_position(TcpPose(0.0, -0.45, 0.40), params.tcp_offset)
                self._palm_pose = (np.array(pos), np.array(_down_quat(0.0)))
                self.gripper.float_at(*self._palm_pose)
                self._home_tcp = TcpPose(0.0, -0.45, 0.40)
            self.gripper.open()
            self._safety = SafetyState.NORMAL
            self._steps(PHYSICS_HZ // 4)

    def disconnect(self) -> None:
        with self.lock:
            if self.world is not None and self._own_world:
                self.world.close()
                self.world = None
            self.gripper = None
            self.arm = None
            self._safety = SafetyState.DISCONNECTED

    @property
    def is_connected(self) -> bool:
        return self.gripper is not None

    def _need(self):
        if self.gripper is None:
            raise AdapterError("sim adapter is not connected (call connect())")
        if self._safety in (SafetyState.PROTECTIVE_STOP, SafetyState.EMERGENCY_STOP):
            raise SafetyStop(f"robot in {self._safety.value}")

    # ------------------------------------------------------------------ geometry
    @staticmethod
    def _tool_position(tcp: TcpPose, offset: float):
        """Flange (tool0 / palm) position of a top-down TCP pose: offset above the TCP."""
        return (tcp.x, tcp.y, tcp.z + offset)

    def tcp_pose(self) -> TcpPose:
        with self.lock:
            self._need_connected()
            if self.arm is not None:
                pos, orn = self.arm.tool_pose()
            else:
                pos, orn = self._p.getBasePositionAndOrientation(self.gripper.body, physicsClientId=self.world.client)
            R = np.array(self._p.getMatrixFromQuaternion(orn)).reshape(3, 3)
            tcp = np.asarray(pos) + R[:, 2] * self.gripper.params.tcp_offset
            return TcpPose(float(tcp[0]), float(tcp[1]), float(tcp[2]), math.atan2(R[1, 0], R[0, 0]))

    def _need_connected(self):
        if self.gripper is None:
            raise AdapterError("sim adapter is not connected (call connect())")

    # ------------------------------------------------------------------ stepping
    def _steps(self, n: int) -> None:
        for _ in range(n):
            self.world.step(1)
            self.sim_time += 1.0 / PHYSICS_HZ

    def _tick(self) -> None:
        """One control tick: check stop / safety, step the physics TICK_STEPS times."""
        if self._stop.is_set():
            raise MotionInterrupted("motion stopped")
        with self.lock:
            t0 = time.perf_counter()
            self._steps(TICK_STEPS)
            self._tick_count += 1
            if self.arm is not None and self._tick_count % 8 == 0:
                self._check_arm_contacts()
        if self.realtime:
            time.sleep(max(0.0, TICK_STEPS / PHYSICS_HZ - (time.perf_counter() - t0)))

    def _check_arm_contacts(self) -> None:
        """A collision of the arm links with the table or basket is a protective stop."""
        for static in (self.world.table_id, self.world.basket_id):
            if self._p.getContactPoints(self.arm.body, static, physicsClientId=self.world.client):
                self._safety = SafetyState.PROTECTIVE_STOP
                self.arm.command(self.arm.q(), 0.0)
                raise SafetyStop("protective stop: the arm collided with the cell")

    def _command_tcp(self, tcp: TcpPose, rest=None) -> float:
        """Set the arm's joint targets (or the floating constraint) for a TCP pose; IK error (m)."""
        off = self.gripper.params.tcp_offset
        pos, orn = self._tool_position(tcp, off), _down_quat(tcp.yaw)
        if self.arm is None:
            self._palm_pose = (np.array(pos), np.array(orn))
            self.gripper.float_at(pos, orn)
            return 0.0
        r = self.arm.ik(pos, orn, rest=rest if rest is not None else self._ready_q)
        self.arm.command(r.q)
        return r.position_error

    # ------------------------------------------------------------------ motion
    def move_linear(self, pose: TcpPose, speed: float) -> None:
        if not (math.isfinite(speed) and speed > 0):
            raise AdapterError(f"speed must be > 0 m/s, got {speed}")
        with self.lock:
            self._need()
            self.motion_count += 1
            if self._at_home and self.arm is not None:
                self._move_joints(self._ready_q, 1.5)
                self._at_home = False
            start = self.tcp_pose()
            goal = TcpPose(pose.x, pose.y, pose.z, self._best_yaw(pose, start.yaw))
        dist = start.distance(goal)
        # Rotation counts as 0.1 m per rad of yaw for the profile's duration.
        T, s = trapezoid(max(dist, 0.1 * abs(goal.yaw - start.yaw)), speed, self.accel)
        t = 0.0
        dt = TICK_STEPS / PHYSICS_HZ
        while t < T:
            t += dt
            k = s(t)
            with self.lock:
                err = self._command_tcp(TcpPose(start.x + k * (goal.x - start.x), start.y + k * (goal.y - start.y),
                                                start.z + k * (goal.z - start.z),
                                                start.yaw + k * (goal.yaw - start.yaw)))
            if err > 0.005:
                raise AdapterError(f"pose ({goal.x:.3f}, {goal.y:.3f}, {goal.z:.3f}) is out of the arm's reach "
                                   f"(IK error {err * 1000:.1f} mm)")
            self._tick()
        self._settle(goal)

    def _best_yaw(self, pose: TcpPose, current: float) -> float:
        """Of the yaws equivalent modulo pi (symmetric hand), the one nearest the current yaw whose
        wrist-3 angle stays clear of its +-pi limit (checked by IK at the goal)."""
        near = _closest_yaw(pose.yaw, current)
        if self.arm is None:
            return near
        best, best_cost = near, None
        for k in (0, -1, 1):
            yaw = near + k * math.pi
            r = self.arm.ik(self._tool_position(pose.with_z(pose.z), self.gripper.params.tcp_offset),
                            _down_quat(yaw), rest=self._ready_q)
            margin = math.pi - abs(float(r.q[5]))
            cost = (r.position_error > 1e-3 or r.orientation_error > 1e-2 or margin < 0.3, abs(k))
            if best_cost is None or cost < best_cost:
                best, best_cost = yaw, cost
        return best

    def _settle(self, goal: TcpPose, tol: float = 0.001, timeout: float = 0.5) -> None:
        """Hold the goal until the TCP is within `tol` (m) or `timeout` (s) of simulated time."""
        with self.lock:
            self._command_tcp(goal)
        for _ in range(int(timeout * PHYSICS_HZ / TICK_STEPS)):
            if self.tcp_pose().distance(goal) < tol:
                return
            self._tick()

    def _move_joints(self, q_goal, speed: float) -> None:
        """Joint-space move (rad) with the largest joint moving at `speed` rad/s."""
        q0 = self.arm.q()
        q_goal = np.asarray(q_goal, float)
        T, s = trapezoid(float(np.max(np.abs(q_goal - q0))), speed, 3.0)
        t, dt = 0.0, TICK_STEPS / PHYSICS_HZ
        while t < T:
            t += dt
            with self.lock:
                self.arm.command(q0 + s(t) * (q_goal - q0))
            self._tick()
        for _ in range(int(0.5 * PHYSICS_HZ / TICK_STEPS)):
            if np.max(np.abs(self.arm.q() - q_goal)) < 2e-3:
                break
            self._tick()

    def home(self, speed: float | None = None) -> None:
        with self.lock:
            self._need()
            self.motion_count += 1
        if self.arm is None:
            self.move_linear(self._home_tcp, speed or 0.25)
            return
        if not self._at_home:
            here = self.tcp_pose()
            if here.z < READY_TCP[2] - 1e-3:
                self.move_linear(here.with_z(READY_TCP[2]), speed or 0.25)
            self.move_linear(TcpPose(*READY_TCP, 0.0), speed or 0.25)
            self._move_joints(self._home_q, 1.5)
            self._at_home = True

    def gripper_open(self, width: float | None = None) -> None:
        with self.lock:
            self._need()
            self.motion_count += 1
            self.gripper.open(width)
        self.wait(0.35)

    def gripper_close(self, pressure: float = 1.0, wait: bool = True) -> None:
        if not (math.isfinite(pressure) and 0 < pressure <= 1):
            raise AdapterError(f"pressure must be in (0, 1], got {pressure}")
        with self.lock:
            self._need()
            self.motion_count += 1
            self.gripper.close(pressure)
        if wait:
            self.wait(0.6)

    def wait(self, seconds: float) -> None:
        for _ in range(max(0, int(round(seconds * PHYSICS_HZ / TICK_STEPS)))):
            self._tick()

    # ------------------------------------------------------------------ state
    def gripper_state(self) -> GripperState:
        with self.lock:
            self._need_connected()
            r = self.gripper.reading()
            tips = self.gripper.fingertip_positions()
            gap = float(np.linalg.norm(tips[0, :2] - tips[1, :2])) - self.gripper.params.finger_thickness
            holding = None
            if self._target is not None and r.closing:
                holding = self.gripper.touching(self._target)
            return GripperState(max(0.0, gap), r.pressure, r.closing, holding)

    def safety_state(self) -> SafetyState:
        return self._safety

    def stop(self) -> None:
        self._stop.set()
        with self.lock:
            if self.arm is not None:
                self.arm.command(self.arm.q(), 1.0)  # hold here

    def clear_stop(self) -> None:
        self._stop.clear()
        if self._safety == SafetyState.PROTECTIVE_STOP:
            self._safety = SafetyState.NORMAL

    # ------------------------------------------------------------------ camera
    @property
    def camera_id(self) -> str | None:
        return self._camera_id

    def capture_frame(self):
        """One fuzzy-depth frame (fsg.frames.RGBDFrame) of the overhead camera."""
        from fsg.frames import RGBDFrame
        with self.lock:
            self._need_connected()
            f = self.world.capture()
        return RGBDFrame(rgb=f.rgb, depth=f.depth.astype(np.float32), intrinsics=f.camera.intrinsics,
                         T_world_camera=f.camera.T_world_camera, table_plane=f.table_plane.coefficients,
                         stamp_ns=time.time_ns(), camera_id=self._camera_id)
