"""FSG executor: the Zenoh worker that executes grasp plans with a robot adapter.

Modules: `config` (settings), `journal` (SQLite at-most-once journal), `sequence` (the soft
grasping primitives as adapter motions), `worker` (Zenoh session, queue, status), `client`
(Python API for cell software), `cli` (`fsg executor ...`, `fsg status`), `adapters`
(`base.RobotAdapter`, `sim.SimAdapter` on PyBullet, `ur_rtde.URRTDEAdapter`).
"""
