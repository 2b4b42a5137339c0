"""One grasp job as a sequence of adapter motions: the paper's two soft grasping primitives
(Sec. III-C, Fig. 4), lift and hold, place in the basket, home.

Primitive 1 (flat / small): fingertips down to z1 (pressed onto the table, the soft fingers
deform), then close while moving up. Primitive 2 (normal): close at the closing height that
`fsg.primitives.select_primitive` computes. Heights are fingertip (TCP) heights above the table,
world frame z up, metres.

`run_grasp` reports progress through `report(state, **fields)` and raises `GraspFailed` with a
reason when the world (or the hand) says the grasp did not work; `MotionInterrupted` /
`SafetyStop` from the adapter propagate to the caller.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

from fsg.primitives import PrimitiveChoice
from fsg.schemas import JobState
from pydantic import Field
from pydantic.dataclasses import dataclass as pydantic_dataclass

from .adapters.base import AdapterError, RobotAdapter, TcpPose
from .capabilities import SimControl


class GraspFailed(AdapterError):
    """The grasp was executed but did not succeed (reason in the message)."""


@pydantic_dataclass(frozen=True)
class MotionConfig:
    """Speeds (m/s), heights (m above the table), durations (s) of the job sequence, world frame.
    These are the executor's motion settings too (`FSG_EXECUTOR_MOTION__<FIELD>`, fsg_executor.config);
    the squeeze is the hand's (`HandSettings.pressure`, `flat_pressure`)."""

    safe_z: float = 0.25  # TCP height for transfers above the workspace
    move_speed: float = Field(0.25, gt=0, le=1.0)  # UR default tool speed
    approach_speed: float = Field(0.06, gt=0, le=0.5)  # last `approach_clearance` before the closing height
    approach_clearance: float = 0.04
    lift_speed: float = Field(0.15, gt=0, le=1.0)
    close_lift: float = 0.015  # primitive 1: rise while closing
    close_lift_speed: float = 0.01
    close_lift_delay_s: float = 0.15  # primitive 1: fingers start sweeping along the table first
    lift_min_height: float = 0.10  # object's lowest point above the table to count as lifted
    hold_s: float = Field(2.0, ge=0)
    basket_x: float = 0.0  # basket centre, world frame
    basket_y: float = 0.40
    basket_clearance: float = 0.10  # object's lowest point above the basket walls' base when released
    settle_s: float = 0.8
    release_height: float = 0.015  # object's lowest point above the basket floor at release (m): placed, not dropped

    @property
    def basket_xy(self) -> tuple[float, float]:
        return (self.basket_x, self.basket_y)


@dataclass(frozen=True)
class GraspTarget:
    """Where to grasp: world x, y (m), yaw of the closing axis (rad), opening width (m)."""

    x: float
    y: float
    yaw: float
    width: float


Report = Callable[..., None]


def _check(adapter: RobotAdapter, cfg: MotionConfig, what: str) -> None:
    held = adapter.object_held(cfg.lift_min_height)
    if held is None:  # the adapter cannot tell: trust the hand
        held = adapter.gripper_state().holding
    if held is False:
        raise GraspFailed(what)


def run_grasp(adapter: RobotAdapter, target: GraspTarget, choice: PrimitiveChoice, cfg: MotionConfig,
              report: Report, pressure: float = 1.0, flat_pressure: float = 1.0) -> dict:
    """Execute one grasp; returns a detail dict (heights used). Raises GraspFailed on failure.
    pressure / flat_pressure: the hand's squeeze 0..1 for primitive 2 / primitive 1 (a gentler one
    keeps the nails from cutting into thin objects)."""
    if isinstance(adapter, SimControl):  # a simulated world judges the object at the grasp
        adapter.begin_job((target.x, target.y))
    above = TcpPose(target.x, target.y, cfg.safe_z, target.yaw)
    close_z = float(choice.close_height)
    report(JobState.MOVING, detail={"to": [target.x, target.y, cfg.safe_z], "yaw_rad": target.yaw})
    adapter.gripper_open(target.width)
    adapter.move_linear(above, cfg.move_speed)

    report(JobState.APPROACHING, detail={"close_height_m": close_z})
    adapter.move_linear(above.with_z(close_z + cfg.approach_clearance), cfg.move_speed)
    adapter.move_linear(above.with_z(close_z), cfg.approach_speed)

    report(JobState.CLOSING, detail={"close_height_m": close_z, "close_while_lifting": choice.close_while_lifting})
    if choice.close_while_lifting:
        adapter.gripper_close(flat_pressure, wait=False)
        adapter.wait(cfg.close_lift_delay_s)
        adapter.move_linear(above.with_z(close_z + cfg.close_lift), cfg.close_lift_speed)
        adapter.wait(0.2)
    else:
        adapter.gripper_close(pressure)

    # Lift so that the object's lowest point (at most the closing height below the TCP) clears
    # lift_min_height with a margin.
    lift_z = max(cfg.safe_z, close_z + cfg.lift_min_height + 0.05)
    report(JobState.LIFTING, detail={"to_z": lift_z, "hold_s": cfg.hold_s})
    adapter.move_linear(above.with_z(lift_z), cfg.lift_speed)
    _check(adapter, cfg, f"object not lifted {cfg.lift_min_height * 100:.0f} cm above the table")
    adapter.wait(cfg.hold_s)
    _check(adapter, cfg, f"object slipped during the {cfg.hold_s:.0f} s hold")

    transit_z = max(lift_z, close_z + cfg.basket_clearance + 0.08)
    report(JobState.PLACING, detail={"basket_xy": list(cfg.basket_xy)})
    over = TcpPose(cfg.basket_xy[0], cfg.basket_xy[1], transit_z, target.yaw)
    adapter.move_linear(over, cfg.move_speed)
    _check(adapter, cfg, "object dropped during the transfer to the basket")
    # Lower the object to `release_height` above the basket floor before letting go.
    adapter.move_linear(over.with_z(max(close_z, 0.0) + cfg.release_height), cfg.lift_speed)
    adapter.gripper_open()
    adapter.wait(cfg.settle_s)
    adapter.move_linear(over, cfg.move_speed)
    placed = adapter.object_placed()
    if placed is False:
        raise GraspFailed("object not in the basket after release")
    return {"close_height_m": close_z, "lift_z_m": lift_z, "placed_verified": placed is True}


def retreat(adapter: RobotAdapter, cfg: MotionConfig) -> None:
    """Safe recovery after an interruption or failure: open, move straight up, home."""
    adapter.clear_stop()
    adapter.gripper_open()
    rise_and_home(adapter, cfg)


def rise_and_home(adapter: RobotAdapter, cfg: MotionConfig) -> None:
    """Straight up to `safe_z` when the TCP is below it (a joint move from near the table could
    sweep through it), then home. The executor's start-up (after a crash the arm stands wherever
    it stopped) and `retreat`."""
    here = adapter.tcp_pose()
    if here.z < cfg.safe_z:
        adapter.move_linear(here.with_z(cfg.safe_z), cfg.move_speed)
    adapter.home()
