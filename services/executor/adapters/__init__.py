"""Robot adapters behind one interface (`base.RobotAdapter`); import implementations lazily:
`sim` needs pybullet (the sim extra), `ur_rtde` needs the ur_rtde package (the ur extra)."""

from .base import (
    AdapterError,
    GripperState,
    MotionInterrupted,
    RobotAdapter,
    SafetyState,
    SafetyStop,
    TcpPose,
)

__all__ = ["AdapterError", "GripperState", "MotionInterrupted", "RobotAdapter", "SafetyState", "SafetyStop",
           "TcpPose", "make_adapter"]


def make_adapter(kind: str, **kwargs) -> RobotAdapter:
    """'sim' -> SimAdapter, 'ur-rtde' -> URRTDEAdapter (keyword arguments passed through)."""
    if kind == "sim":
        from .sim import SimAdapter
        return SimAdapter(**kwargs)
    if kind in ("ur-rtde", "ur_rtde"):
        from .ur_rtde import URRTDEAdapter
        return URRTDEAdapter(**kwargs)
    raise ValueError(f"unknown adapter {kind!r}; expected 'sim' or 'ur-rtde'")
