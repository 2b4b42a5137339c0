"""Settings of the UR RTDE adapter (`FSG_EXECUTOR_UR__*`, part of fsg_executor.config.ExecutorConfig).
World frame, metres, radians (README "Conventions")."""

from __future__ import annotations

from pydantic import BaseModel


class URSettings(BaseModel):
    """UR RTDE adapter: robot (or URSim) host, base pose in the world, gripper driver."""

    host: str = "127.0.0.1"
    base_x: float = -0.50
    base_y: float = 0.0
    base_z: float = 0.0
    base_yaw: float = 0.0
    tcp_offset_z: float = 0.121  # flange to fingertips of the soft hand, m (set on the robot as TCP)
    acceleration: float = 0.5
    gripper: str = "none"  # "none" (no hand attached) or "module:Class" of a GripperDriver
