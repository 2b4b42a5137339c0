"""An in-process simulated cell for the benchmarks: the real inference service under uvicorn on
a loopback port, the real executor worker (Zenoh peer on loopback, PyBullet UR5 + soft gripper)
built into the same SimWorld the benchmark drops objects into, and a Zenoh client that publishes
plans and follows their status. Nothing is mocked; only the process boundary is saved.
"""

from __future__ import annotations

import numpy as np


class SimCell:
    """World + service + (optionally) executor, wired as in a real cell, in one process. sigma_k: the
    executor hand's `sigma_k` (fsg.primitives.HandConstants; None: the executor's configured one)."""

    def __init__(self, sensor: str = "fuzzy", seed: int = 0, models_dir: str = "models",
                 executor: bool = True, cell: str = "bench", threads: int = 1, sigma_k: float | None = None):
        from fsg.grasp_client import GraspClient
        from fsg.sim.scene import SimWorld
        from fsg_inference.app import create_app
        from fsg_inference.server_thread import ServerThread
        from fsg_inference.settings import Settings

        self.cell = cell
        self.world = SimWorld(seed=seed, sensor=sensor)
        settings = Settings(models_dir=models_dir, execute_enabled=False, intra_op_threads=threads,
                            log_json=False, log_level="WARNING", cell=cell)
        self.service = ServerThread(create_app(settings)).start()
        self.grasp_client = GraspClient(self.service.url)
        self.executor = None
        if executor:
            import dataclasses

            from fsg_executor.config import ExecutorConfig

            from .inprocess_executor import InProcessExecutor

            # the configured hand (FSG_EXECUTOR_HAND__*) with only its sigma_k replaced
            extra = {} if sigma_k is None else {
                "hand": dataclasses.replace(ExecutorConfig(cell=cell).hand, sigma_k=sigma_k)}
            self.executor = InProcessExecutor(self.world, cell=cell, **extra)

    def scene(self):
        """Context for direct changes of the world (drops, captures) that must not race the worker."""
        import contextlib

        return self.executor.scene() if self.executor is not None else contextlib.nullcontext(self.world)

    def execute(self, plan, timeout_s: float = 120.0) -> dict:
        """Publish the plan on Zenoh and wait for its final status (a dict of the last event)."""
        if self.executor is None:
            raise RuntimeError("this cell was built without an executor")
        return self.executor.execute(plan, timeout_s)

    def close(self) -> None:
        if self.executor is not None:
            self.executor.close()
        self.grasp_client.close()
        self.service.stop(timeout=10)
        self.world.close()


def capture_known(world, rng: np.random.Generator, draw=None, sensor: str | None = None):
    """One frame of `world` and the camera as the cell knows it; call under `SimCell.scene()`.

    draw (fsg.sim.randomise.WorldDraw, or None for the layout): the frame renders the draw's true
    camera, light, table and sensor, and the returned camera / plane are what a calibrated cell
    would send: the drawn intrinsics with the recorded T_world_camera and table plane (the draw's
    small calibration error, fsg.sim.randomise.recorded_extrinsic / recorded_plane). The world's
    camera, light, table colour and sensor are restored afterwards. sensor "ideal": true depth
    (same RGB) whatever the draw's sensor. Returns (SimFrame, PinholeCamera with T_world_camera in
    metres, TablePlane in the camera frame)."""
    from fsg.geometry import PinholeCamera
    from fsg.sim.randomise import recorded_extrinsic, recorded_plane

    if draw is None:
        frame = world.capture(rng)
        return frame, frame.camera, frame.table_plane
    try:
        world.apply_draw(draw)
        if sensor == "ideal":
            world.sensor = "ideal"
        frame = world.capture(rng)
    finally:
        world.apply_draw(None)  # the world's own camera, light, table and sensor again
    known = PinholeCamera(frame.camera.intrinsics, recorded_extrinsic(frame.camera.T_world_camera, draw))
    return frame, known, recorded_plane(frame.table_plane, draw)
