"""The simulation adapter: a PyBullet UR5 (or a floating hand) with the soft gripper in a
fsg.sim SimWorld; config_sim.py (its settings), sim_adapter.py (the adapter). pybullet is imported
when the adapter connects."""

from .config_sim import SimSettings
from .sim_adapter import SimAdapter

__all__ = ["SimAdapter", "SimSettings"]
