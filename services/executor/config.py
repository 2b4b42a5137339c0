"""Executor settings (pydantic-settings): environment variables `FSG_EXECUTOR_<FIELD>` (nested with
`__`, e.g. `FSG_EXECUTOR_ZENOH__CONNECT='["tcp/10.0.0.2:7447"]'`), overridden by CLI flags.

Units: metres, radians, seconds, world frame (README "Conventions": z up, table top z = 0).
"""

from __future__ import annotations

from pathlib import Path
from typing import Literal

from fsg.primitives import HandConstants
from fsg.zenoh_config import zenoh_config
from pydantic import BaseModel, Field, model_validator
from pydantic_settings import BaseSettings, SettingsConfigDict

from .adapters.sim.config_sim import SimSettings
from .adapters.ur_rtde.config_ur_rtde import URSettings
from .grasp_sequence import MotionConfig


class ZenohSettings(BaseModel):
    """One Zenoh session: a peer listening on loopback (no router needed), or a client of a
    router (`mode="client"`, `connect=[router endpoint]`). Multicast scouting off by default."""

    mode: Literal["peer", "client"] = "peer"
    listen: list[str] = Field(default_factory=lambda: ["tcp/127.0.0.1:7447"])
    connect: list[str] = Field(default_factory=list)
    multicast_scouting: bool = False

    def to_zenoh_config(self):
        """The zenoh.Config (fsg.zenoh_config): a client listens on nothing, a peer on `listen`."""
        return zenoh_config(self.mode, self.connect, self.listen if self.mode == "peer" else None,
                            self.multicast_scouting)


class HandSettings(BaseModel):
    """The hand's primitive constants (fsg.primitives.HandConstants) and its opening range (m)."""

    z1: float = -0.004
    h_c: float = 0.015
    grip_depth: float = 0.035  # primitive 2 closes this far below the top (a lying 6-7 cm bottle at its equator)
    agree_tol: float = 0.015
    sigma_k: float = 2.0  # plausible heights h* +- sigma_k x the plan's sigma_m
    finger_reach: float = 0.095  # fingertips at most this far below a top (palm 100.9 mm above them)
    min_width: float = 0.003
    # A plan width is the object's extent plus an 8 mm finger margin each side (fsg.sim.labels).
    # The soft gripper opens to the plan width + 0.02 m, saturated at its 0.11 m gap, so a plan is
    # refused only when the object inside it (width - 0.016 m) could not pass the open fingers.
    max_width: float = 0.125
    pressure: float = Field(1.0, gt=0, le=1)
    flat_pressure: float = Field(1.0, gt=0, le=1)  # primitive 1 (flat / small, close while lifting)

    def constants(self) -> HandConstants:
        return HandConstants(z1=self.z1, h_c=self.h_c, grip_depth=self.grip_depth, agree_tol=self.agree_tol,
                             sigma_k=self.sigma_k, finger_reach=self.finger_reach)


class WorkspaceSettings(BaseModel):
    """Box (world frame, m) a plan's grasp centre must lie in; the default is the drop area
    |x|, |y| <= 0.15 plus a margin."""

    x_min: float = -0.18
    x_max: float = 0.18
    y_min: float = -0.18
    y_max: float = 0.18
    z_min: float = -0.03
    z_max: float = 0.30

    @model_validator(mode="after")
    def _ordered(self):
        for a in ("x", "y", "z"):
            if getattr(self, f"{a}_min") >= getattr(self, f"{a}_max"):
                raise ValueError(f"workspace {a}_min must be < {a}_max")
        return self


class MotionSettings(BaseModel):
    safe_z: float = 0.25
    move_speed: float = Field(0.25, gt=0, le=1.0)
    approach_speed: float = Field(0.06, gt=0, le=0.5)
    lift_speed: float = Field(0.15, gt=0, le=1.0)
    hold_s: float = Field(2.0, ge=0)
    lift_min_height: float = 0.10
    basket_x: float = 0.0
    basket_y: float = 0.40

    def motion(self, pressure: float, flat_pressure: float | None = None) -> MotionConfig:
        return MotionConfig(safe_z=self.safe_z, move_speed=self.move_speed, approach_speed=self.approach_speed,
                            lift_speed=self.lift_speed, hold_s=self.hold_s, lift_min_height=self.lift_min_height,
                            basket_xy=(self.basket_x, self.basket_y), pressure=pressure,
                            flat_pressure=pressure if flat_pressure is None else flat_pressure)


class ExecutorConfig(BaseSettings):
    model_config = SettingsConfigDict(env_prefix="FSG_EXECUTOR_", env_nested_delimiter="__", extra="ignore")

    cell: str = "cell1"
    executor_id: str = "exec1"
    adapter: Literal["sim", "ur-rtde"] = "sim"
    queue_capacity: int = Field(4, ge=1, le=1000)
    journal_path: Path = Path("executor-journal.sqlite")
    stale_plan_s: float = 0.0  # > 0: reject plans older than this (created_at), 0 = off
    zenoh: ZenohSettings = Field(default_factory=ZenohSettings)
    hand: HandSettings = Field(default_factory=HandSettings)
    workspace: WorkspaceSettings = Field(default_factory=WorkspaceSettings)
    motion: MotionSettings = Field(default_factory=MotionSettings)
    sim: SimSettings = Field(default_factory=SimSettings)
    ur: URSettings = Field(default_factory=URSettings)
