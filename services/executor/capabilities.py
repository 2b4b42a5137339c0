"""Small capability protocols an adapter may offer besides `RobotAdapter` (docs/architecture.md).

The worker registers the matching Zenoh services only for an adapter that has them
(`isinstance(adapter, Camera)`): today the simulation (adapters.sim.SimAdapter) offers both; a real
UR offers neither, and its camera is a separate node.
"""

from __future__ import annotations

from typing import Protocol, runtime_checkable


@runtime_checkable
class Camera(Protocol):
    """A camera served on `fsg/<cell>/camera/<camera_id>/frame`."""

    @property
    def camera_id(self) -> str: ...

    def capture_frame(self):
        """One RGB-D frame (fsg.frames.RGBDFrame), the arm out of view."""


@runtime_checkable
class SimControl(Protocol):
    """A simulated world: reset on `fsg/<cell>/executor/<id>/sim/reset`, counted in the state, and
    judging each job's object (named in the final status event)."""

    def reset_scene(self, families: list[str], seed: int = 0, split: str = "test") -> list[dict]:
        """Clear the table and drop one object per family or user-object name; the spawned objects
        (body_id, shape_id, family, categories, position in the world frame, m)."""

    def objects_on_table(self) -> int:
        """How many objects lie on the table inside the workspace."""

    def begin_job(self, target_xy: tuple[float, float]) -> None:
        """Before a job: the grasp position (world, m), so the world knows which object it judges."""

    def target_info(self) -> dict | None:
        """The object of the current / last job (shape id, family, categories), or None."""
