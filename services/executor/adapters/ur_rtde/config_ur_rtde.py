"""Settings of the UR RTDE adapter (`FSG_EXECUTOR_UR__*`, part of fsg_executor.config.ExecutorConfig).
World frame, metres, radians (README "Conventions")."""

from __future__ import annotations

from pydantic import BaseModel, model_validator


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
    # The adapter's own TCP box (world frame, m), a second line behind the plan checks
    # (ur_rtde_adapter.TCP_LIMITS): a target outside it is refused before it reaches the robot.
    limit_x_min: float = -0.45
    limit_x_max: float = 0.45
    limit_y_min: float = -0.45
    limit_y_max: float = 0.65
    limit_z_min: float = -0.03
    limit_z_max: float = 0.70

    @model_validator(mode="after")
    def _ordered(self):
        for lo, hi in self.tcp_limits():
            if lo >= hi:
                raise ValueError("ur limit_<axis>_min must be < limit_<axis>_max")
        return self

    def tcp_limits(self) -> tuple:
        return ((self.limit_x_min, self.limit_x_max), (self.limit_y_min, self.limit_y_max),
                (self.limit_z_min, self.limit_z_max))
