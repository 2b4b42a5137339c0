"""A fake of ur_rtde's RTDEControlInterface / RTDEReceiveInterface (the one allowed fake: there is
no UR here). Same method names and parameter names as ur_rtde 1.5+; a shared `FakeRobot` moves
the TCP linearly in wall time at the commanded speed, so asynchronous moves, stopL and
protective stops behave like the controller's."""

from __future__ import annotations

import threading
import time

import numpy as np


class FakeRobot:
    def __init__(self, pose=(0.4, 0.1, 0.3, 3.14159, 0.0, 0.0), time_scale: float = 10.0):
        self.lock = threading.Lock()
        self.pose = np.array(pose, float)
        self.start = self.pose.copy()
        self.target = self.pose.copy()
        self.t0 = 0.0
        self.duration = 0.0
        self.time_scale = time_scale  # run motions this many times faster than real time
        self.protective_stop = False
        self.emergency_stop = False
        self.tcp = None
        self.calls: list[tuple] = []
        self.connected = True
        self.q = [0.0] * 6

    def current(self) -> np.ndarray:
        with self.lock:
            if self.duration <= 0:
                return self.pose.copy()
            k = min(1.0, (time.monotonic() - self.t0) / self.duration)
            p = self.start + k * (self.target - self.start)
            if k >= 1.0:
                self.pose, self.duration = self.target.copy(), 0.0
            return p

    def moving(self) -> bool:
        self.current()
        return self.duration > 0

    def begin(self, target, speed):
        cur = self.current()
        with self.lock:
            self.start = cur
            self.pose = cur
            self.target = np.array(target, float)
            dist = float(np.linalg.norm(self.target[:3] - cur[:3]))
            self.duration = max(dist / speed / self.time_scale, 1e-3)
            self.t0 = time.monotonic()

    def halt(self):
        cur = self.current()
        with self.lock:
            self.pose, self.target, self.duration = cur, cur, 0.0


class FakeRTDEControlInterface:
    def __init__(self, hostname: str, frequency: float = -1.0, flags: int = 1, ur_cap_port: int = 50002,
                 rt_priority: int = 0, robot: FakeRobot | None = None):
        self.hostname = hostname
        self.robot = robot or FakeRobot()

    def setTcp(self, arg0):  # ur_rtde's binding names it arg0 (the TCP offset pose)
        self.robot.tcp = list(arg0)
        self.robot.calls.append(("setTcp", list(arg0)))
        return True

    def moveL(self, pose, speed=0.25, acceleration=1.2, asynchronous=False):
        self.robot.calls.append(("moveL", list(pose), speed, acceleration, asynchronous))
        if self.robot.protective_stop:
            return False
        self.robot.begin(pose, speed)
        if not asynchronous:
            while self.robot.moving():
                time.sleep(0.001)
        return True

    def moveJ(self, q, speed=1.05, acceleration=1.4, asynchronous=False):
        self.robot.calls.append(("moveJ", list(q), speed, acceleration, asynchronous))
        self.robot.q = list(q)
        return not self.robot.protective_stop

    def stopL(self, a=10.0, asynchronous=False):
        self.robot.calls.append(("stopL", a, asynchronous))
        self.robot.halt()

    def getAsyncOperationProgress(self):
        return 0 if self.robot.moving() else -1

    def isConnected(self):
        return self.robot.connected

    def stopScript(self):
        self.robot.calls.append(("stopScript",))

    def disconnect(self):
        self.robot.calls.append(("disconnect_c",))


class FakeRTDEReceiveInterface:
    def __init__(self, hostname: str, frequency: float = -1.0, variables=(), verbose: bool = False,
                 use_upper_range_registers: bool = False, rt_priority: int = 0, robot: FakeRobot | None = None):
        self.hostname = hostname
        self.robot = robot or FakeRobot()

    def getActualTCPPose(self):
        return self.robot.current().tolist()

    def isProtectiveStopped(self):
        return self.robot.protective_stop

    def isEmergencyStopped(self):
        return self.robot.emergency_stop

    def isConnected(self):
        return self.robot.connected

    def disconnect(self):
        self.robot.calls.append(("disconnect_r",))
