"""Helpers of the executor tests (imported by the tests and by conftest's fixtures): objects
placed at known poses, ground-truth plans, an in-process cell."""

from __future__ import annotations

import math
import uuid

from fsg.net import free_port


def family_spec(family: str, split: str = "test", index: int = 0):
    from fsg.sim.objects import object_library
    return [s for s in object_library(split) if s.family == family][index]


def place(world, spec, x=0.03, y=-0.02, yaw=0.3):
    """Put `spec` upright at (x, y) with a yaw, settle; returns the body id."""
    import pybullet as p
    b = world.add_object(spec, (x, y, spec.dims[2] / 2 + 0.002), p.getQuaternionFromEuler((0, 0, yaw)))
    world.settle()
    return b


def truth_plan(world, body, spec, job_id=None, **kw):
    """A GraspPlan from the true pose and height of an upright object: across its narrower side."""
    import pybullet as p
    from fsg.schemas import FrameInfo, GraspPlan, PlanGrasp, PlanHeights
    (x, y, _z), q = world.object_pose(body)
    yaw = p.getEulerFromQuaternion(q)[2]
    d = spec.dims
    gyaw, width = (yaw, d[0]) if d[0] <= d[1] else (yaw + math.pi / 2, d[1])
    h = world.object_top_height(body)
    fields = dict(job_id=job_id or uuid.uuid4().hex,
                  grasp=PlanGrasp(x=x, y=y, z=h, yaw_rad=math.atan2(math.sin(gyaw), math.cos(gyaw)),
                                  width_m=min(width + 0.01, 0.10)),
                  heights=PlanHeights(predicted_m=h, measured_m=h), frame=FrameInfo())
    fields.update(kw)
    return GraspPlan(**fields)


class Cell:
    """A worker (SimAdapter on its own SimWorld) and a client, on one free loopback port."""

    def __init__(self, tmp_path, queue_capacity=4, hold_s=2.0, executor_id="exec1", sigma_k=None):
        from fsg.sim.scene import SimWorld
        from fsg_executor.adapters.sim import SimAdapter
        from fsg_executor.client import ExecutorClient
        from fsg_executor.config import ExecutorConfig, HandSettings, ZenohSettings
        from fsg_executor.grasp_sequence import MotionConfig
        from fsg_executor.worker import Worker
        self.port = free_port()
        self.endpoint = f"tcp/127.0.0.1:{self.port}"
        self.world = SimWorld(seed=0, sensor="ideal")
        self.adapter = SimAdapter(self.world)
        self.config = ExecutorConfig(executor_id=executor_id, queue_capacity=queue_capacity,
                                     journal_path=tmp_path / f"journal-{self.port}.sqlite",
                                     zenoh=ZenohSettings(listen=[self.endpoint]),
                                     motion=MotionConfig(hold_s=hold_s),
                                     **({} if sigma_k is None else {"hand": HandSettings(sigma_k=sigma_k)}))
        self.worker = Worker(self.config, self.adapter).start()
        self.client = ExecutorClient("cell1", connect=[self.endpoint])
        self.client.wait_for_executor(executor_id, timeout=15)

    def close(self):
        self.client.close()
        self.worker.stop()
        self.world.close()

