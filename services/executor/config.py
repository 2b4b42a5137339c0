"""Executor settings (pydantic-settings): environment variables `FSG_EXECUTOR_<FIELD>` (nested with
`__`, e.g. `FSG_EXECUTOR_ZENOH__CONNECT='["tcp/10.0.0.2:7447"]'`), overridden by CLI flags.

Units: metres, radians, seconds, world frame (README "Conventions": z up, table top z = 0).
"""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Literal

from fsg.primitives import HandConstants
from fsg.zenoh_config import zenoh_config
from pydantic import BaseModel, Field, model_validator
from pydantic.dataclasses import dataclass as pydantic_dataclass
from pydantic_settings import BaseSettings, SettingsConfigDict

from .adapters.sim.config_sim import SimSettings
from .adapters.ur_rtde.config_ur_rtde import URSettings
from .grasp_sequence import MotionConfig


class ZenohSettings(BaseModel):
    """One Zenoh session: a peer listening on loopback (no router needed), or a client of a
    router (`mode="client"`, `connect=[router endpoint]`). Multicast scouting off by default.
    `config`: a Zenoh JSON5 file (TLS, `transport.auth.usrpwd` credentials; README "Security"),
    the settings above applied over it; unset: $FSG_ZENOH_CONFIG if set (fsg.zenoh_config)."""

    mode: Literal["peer", "client"] = "peer"
    listen: list[str] = Field(default_factory=lambda: ["tcp/127.0.0.1:7447"])
    connect: list[str] = Field(default_factory=list)
    multicast_scouting: bool = False
    config: Path | None = None

    def to_zenoh_config(self):
        """The zenoh.Config (fsg.zenoh_config): a client listens on nothing, a peer on `listen`."""
        return zenoh_config(self.mode, self.connect, self.listen if self.mode == "peer" else None,
                            self.multicast_scouting, self.config)


@pydantic_dataclass(frozen=True)
class HandSettings(HandConstants):
    """The hand: its primitive constants (declared once, in fsg.primitives.HandConstants: z1, h_c,
    grip_depth, agree_tol, sigma_k, finger_reach), its opening range (m) and its squeeze (0..1)."""

    min_width: float = 0.003
    # A plan width is the object's extent plus an 8 mm finger margin each side (fsg.sim.labels).
    # The soft gripper opens to the plan width + 0.02 m, saturated at its 0.11 m gap, so a plan is
    # refused only when the object inside it (width - 0.016 m) could not pass the open fingers.
    max_width: float = 0.125
    pressure: float = Field(1.0, gt=0, le=1)
    flat_pressure: float = Field(1.0, gt=0, le=1)  # primitive 1 (flat / small, close while lifting)

    def constants(self) -> HandConstants:
        """The primitive constants alone (a plain HandConstants)."""
        return HandConstants(**{f.name: getattr(self, f.name) for f in dataclasses.fields(HandConstants)})


class WorkspaceSettings(BaseModel):
    """Box (world frame, m) a plan's grasp centre must lie in; the default is the drop area
    |x|, |y| <= 0.15 plus a margin."""

    x_min: float = -0.18
    x_max: float = 0.18
    y_min: float = -0.18
    y_max: float = 0.18
    z_min: float = -0.03
    z_max: float = 0.30
    # The cell's table top is world z = 0 (README "Conventions"); a plan's `frame.table_z_m` (the
    # table its camera saw) must agree within this tolerance, or the plan is refused.
    table_z_tolerance: float = Field(0.02, gt=0, le=0.2)

    @model_validator(mode="after")
    def _ordered(self):
        for a in ("x", "y", "z"):
            if getattr(self, f"{a}_min") >= getattr(self, f"{a}_max"):
                raise ValueError(f"workspace {a}_min must be < {a}_max")
        return self


class ExecutorConfig(BaseSettings):
    model_config = SettingsConfigDict(env_prefix="FSG_EXECUTOR_", env_nested_delimiter="__", extra="ignore")

    cell: str = "cell1"
    executor_id: str = "exec1"
    adapter: Literal["sim", "ur-rtde"] = "sim"
    queue_capacity: int = Field(4, ge=1, le=1000)
    # Messages (plans, control) waiting for the intake thread; a plan beyond it gets one failed event.
    inbox_capacity: int = Field(64, ge=1, le=100_000)
    journal_path: Path = Path("executor-journal.sqlite")
    # Plans whose `created_at` is more than this many seconds old (or in the future: clock skew) are
    # refused; 0 turns the check off. Hosts of one cell keep their clocks in step (NTP).
    stale_plan_s: float = Field(30.0, ge=0)
    # Finished jobs older than this are pruned from the journal at start-up (0: kept forever).
    journal_retention_s: float = Field(7 * 24 * 3600.0, ge=0)
    zenoh: ZenohSettings = Field(default_factory=ZenohSettings)
    hand: HandSettings = Field(default_factory=HandSettings)
    workspace: WorkspaceSettings = Field(default_factory=WorkspaceSettings)
    motion: MotionConfig = Field(default_factory=MotionConfig)  # the job sequence's motion (grasp_sequence)
    sim: SimSettings = Field(default_factory=SimSettings)
    ur: URSettings = Field(default_factory=URSettings)
