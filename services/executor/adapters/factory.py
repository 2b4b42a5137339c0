"""The one factory from the executor's configuration to its robot adapter (LeRobot's
`make_robot_from_config`): `cfg.adapter` "sim" or "ur-rtde", each with its own settings
(adapters/sim/config_sim.py, adapters/ur_rtde/config_ur_rtde.py)."""

from __future__ import annotations

from .base import RobotAdapter


def make_adapter(cfg) -> RobotAdapter:
    """The adapter a config (fsg_executor.config.ExecutorConfig) asks for (sim: a SimWorld with the
    configured scene dropped; a bad objects file raises fsg.sim.user_objects.ObjectsFileError
    before anything is built)."""
    if cfg.adapter == "sim":
        return _sim_adapter(cfg)
    from .ur_rtde import URRTDEAdapter, load_gripper_driver

    u = cfg.ur
    return URRTDEAdapter(u.host, base_xyz=(u.base_x, u.base_y, u.base_z), base_yaw=u.base_yaw,
                         tcp_offset_z=u.tcp_offset_z, acceleration=u.acceleration,
                         gripper=load_gripper_driver(u.gripper), tcp_limits=u.tcp_limits())


def _sim_adapter(cfg) -> RobotAdapter:
    from fsg.sim.scene import SimWorld
    from fsg.sim.user_objects import load_objects_file

    from .sim import SimAdapter

    user = load_objects_file(cfg.sim.objects_file) if cfg.sim.objects_file else []
    client = None
    if cfg.sim.gui:
        import pybullet as pb

        client = pb.connect(pb.GUI)
        if client < 0:
            raise RuntimeError("sim.gui: cannot open the PyBullet GUI (no display?); run headless without --gui")
    world = SimWorld(seed=cfg.sim.seed, sensor=cfg.sim.sensor, client=client)
    adapter = SimAdapter(world, camera_id=cfg.sim.camera_id, realtime=cfg.sim.realtime or cfg.sim.gui,
                         objects=user, owns_world=True)
    families = [f for f in cfg.sim.scene.split(",") if f]
    if families:
        adapter.connect()
        adapter.reset_scene(families, seed=cfg.sim.seed, split=cfg.sim.split)
    return adapter
