"""The UR RTDE adapter: a real UR arm (or URSim) through ur_rtde, with a pluggable soft-hand driver;
config_ur_rtde.py (its settings), ur_rtde_adapter.py (the adapter). ur_rtde is imported when the
adapter connects."""

from .config_ur_rtde import URSettings
from .ur_rtde_adapter import GripperDriver, URRTDEAdapter, load_gripper_driver

__all__ = ["GripperDriver", "URRTDEAdapter", "URSettings", "load_gripper_driver"]
