"""Robot adapters behind one interface (`base.RobotAdapter`), in LeRobot's shape: one folder per
adapter with its settings and its implementation (sim/, ur_rtde/), one factory from the config
(factory.make_adapter). `sim` needs pybullet (the sim extra), `ur_rtde` the ur_rtde package (the ur
extra); both are imported when an adapter connects."""

from .base import (
    AdapterError,
    GripperState,
    MotionInterrupted,
    RobotAdapter,
    SafetyState,
    SafetyStop,
    TcpPose,
)
from .factory import make_adapter

__all__ = ["AdapterError", "GripperState", "MotionInterrupted", "RobotAdapter", "SafetyState", "SafetyStop",
           "TcpPose", "make_adapter"]
