"""Settings of the simulation adapter (`FSG_EXECUTOR_SIM__*`, part of fsg_executor.config.ExecutorConfig)."""

from __future__ import annotations

from typing import Literal

from pydantic import BaseModel


class SimSettings(BaseModel):
    """Simulation adapter: world seed, sensor model, served camera id, objects to spawn at start
    (`scene`: comma-separated object families of the `split` or names of the `objects_file`, or ""
    for an empty table); `objects_file`: a YAML / JSON file of user objects (fsg.sim.user_objects)
    whose names the sim reset accepts too."""

    seed: int = 0
    sensor: Literal["fuzzy", "ideal"] = "fuzzy"
    camera_id: str = "sim0"
    scene: str = ""
    split: Literal["train", "test", "holdout"] = "test"
    objects_file: str = ""
    realtime: bool = False
    gui: bool = False  # open the PyBullet GUI (needs a display; implies realtime pacing)
