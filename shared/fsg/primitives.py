"""Soft grasping primitives (paper Sec. III-C, Eq. 7) as pure functions.

World frame (DESIGN.md): z up, heights in metres above the table plane. All closing heights
here are *fingertip* heights above the table: the height of the midpoint between the two
fingertips of the open hand when the fingers start to close.

Mapping from the paper's notation (depth axis pointing down from the camera, d_t the table
depth, I_d the measured depth):

- Eq. 7, h_m* = I_d(x*, y*) - d_t, is a depth difference; here h_m = d_t - I_d(x*, y*) >= 0 for a
  surface above the table (computed as the height of the deprojected reading over the fitted
  plane, which equals d_t - I_d for a camera looking straight down). h* is the network's height
  H(x*, y*), also positive above the table.
- Selection is unchanged: primitive 1 when max(h*, h_m) < h_c, else primitive 2. A missing
  depth reading (h_m = NaN) counts as "no evidence" and only h* decides.
- Primitive 1 (flat / small): the paper's constant height z1 at which the fingertips make tight
  contact with the supporting surface becomes a fingertip height z1 <= 0 (commanded slightly into
  the table; the soft fingers deform passively). The hand closes while moving up.
- Primitive 2 (normal): the paper's z2 = min{z1 + h*, I_d(x*, y*)} is a minimum of depths, i.e.
  the *higher* (safer, no hard collision) of the two estimates of the object's top at the grasp:
  here z_top = max(z1 + h*, h_m). The fingers then close `grip_depth` below that top (the pad
  length of the soft finger that has to overlap the object), never below z1:
  close_height = max(z1, z_top - grip_depth). When that reaches z1 (an object lower than
  z1 + grip_depth) the fingertips are on the table as in primitive 1, and the hand closes while
  moving up as there (a refinement of ours: the paper does not say how primitive 2 closes there).

Alternative z2 rules (for the ablation of the benchmark) are selectable with `rule`:
- "paper": as above.
- "predicted": z_top = z1 + h* (ignore the depth reading; robust to specular spikes).
- "measured": z_top = h_m (plain GG-CNN: trust the depth), falling back to h* when it is missing.
- "consistent": use the measured height when it agrees with h* within `agree_tol`, else the
  prediction (depth readings that contradict the network are treated as sensor artefacts).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from enum import IntEnum

from .geometry import GeometryError

Z2_RULES = ("paper", "predicted", "measured", "consistent")


class Primitive(IntEnum):
    FLAT = 1  # grasping flat / small objects: fingertips on the table, close while moving up
    NORMAL = 2  # grasping normal-sized objects: close at z2


PRIMITIVE_NAMES = {Primitive.FLAT: "flat_small", Primitive.NORMAL: "normal"}


@dataclass(frozen=True)
class HandConstants:
    """Constants of the soft hand (metres, world frame, fingertip heights above the table).

    z1: fingertip height for tight contact with the table (<= 0 presses into it).
    h_c: height threshold between the two primitives.
    grip_depth: how far below the object's top the fingertips close in primitive 2.
    agree_tol: agreement tolerance of h* and h_m for the "consistent" rule.
    """

    z1: float = -0.004
    h_c: float = 0.015
    grip_depth: float = 0.035
    agree_tol: float = 0.015

    def __post_init__(self):
        for name in ("z1", "h_c", "grip_depth", "agree_tol"):
            v = getattr(self, name)
            if not math.isfinite(v):
                raise GeometryError(f"hand constant {name} must be finite, got {v}")
        if self.h_c <= 0:
            raise GeometryError(f"h_c must be > 0 m, got {self.h_c}")
        if self.grip_depth < 0 or self.agree_tol < 0:
            raise GeometryError("grip_depth and agree_tol must be >= 0 m")


@dataclass(frozen=True)
class PrimitiveChoice:
    """Which primitive, the fingertip closing height (m above the table) and why."""

    primitive: Primitive
    close_height: float
    reason: str
    close_while_lifting: bool

    @property
    def name(self) -> str:
        return PRIMITIVE_NAMES[self.primitive]


def _finite(x) -> bool:
    return x is not None and math.isfinite(x)


def select_primitive(h_pred: float, h_meas: float | None, hand: HandConstants = HandConstants(),
                     rule: str = "paper") -> PrimitiveChoice:
    """Choose the primitive (Eq. 7) and its fingertip closing height.

    h_pred: predicted height h* (m above the table). h_meas: measured height h_m (m above the table)
    or None / NaN when the depth reading is missing.
    """
    if rule not in Z2_RULES:
        raise GeometryError(f"unknown z2 rule {rule!r}; expected one of {Z2_RULES}")
    if not _finite(h_pred):
        raise GeometryError(f"predicted height h* must be finite, got {h_pred}")
    has_meas = _finite(h_meas)
    h_max = max(h_pred, h_meas) if has_meas else h_pred
    meas_txt = f"{h_meas * 1000:.1f} mm" if has_meas else "missing"
    if rule == "predicted":
        # This rule trusts only the network, for the selection as well.
        h_max = h_pred
    if h_max < hand.h_c:
        return PrimitiveChoice(
            Primitive.FLAT, hand.z1,
            f"max(h*={h_pred * 1000:.1f} mm, h_m={meas_txt}) < h_c={hand.h_c * 1000:.1f} mm: "
            f"fingertips to z1={hand.z1 * 1000:.1f} mm, close while lifting",
            True)
    z_top = z2_top(h_pred, h_meas if has_meas else None, hand, rule)
    close = max(hand.z1, z_top - hand.grip_depth)
    # A low object (top under z1 + grip_depth) puts the fingertips on the table as in primitive 1:
    # closing there without rising would pin the nails against the table.
    at_table = close <= hand.z1
    return PrimitiveChoice(
        Primitive.NORMAL, close,
        f"max(h*={h_pred * 1000:.1f} mm, h_m={meas_txt}) >= h_c={hand.h_c * 1000:.1f} mm: "
        f"top {z_top * 1000:.1f} mm ({rule} rule), close {close * 1000:.1f} mm above the table"
        + (" (at the table: close while lifting)" if at_table else ""),
        at_table)


def z2_top(h_pred: float, h_meas: float | None, hand: HandConstants, rule: str = "paper") -> float:
    """Estimated height of the object's top at the grasp (m), by the chosen z2 rule."""
    if rule == "predicted" or h_meas is None:
        return hand.z1 + h_pred
    if rule == "paper":
        return max(hand.z1 + h_pred, h_meas)
    if rule == "measured":
        return h_meas
    if rule == "consistent":
        return h_meas if abs(h_meas - h_pred) <= hand.agree_tol else hand.z1 + h_pred
    raise GeometryError(f"unknown z2 rule {rule!r}")
