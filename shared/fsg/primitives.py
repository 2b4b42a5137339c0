"""Soft grasping primitives (paper Sec. III-C, Eq. 7) as pure functions.

World frame (README "Conventions"): z up, heights in metres above the table plane. All closing heights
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
- "fused": the answer's fused height (fsg.height_fusion: h_m where it agrees with h* within
  max(10 mm, 1 sigma), else h*) both selects the primitive and gives the top, instead of
  max(h*, h_m); the consistent rule with a tolerance that widens with the network's sigma.

Height with uncertainty (`h_sigma`, the network's standard deviation of h*, m; None / NaN: the
rules above, unchanged). The object's height is plausibly anywhere in h* +- k sigma (k = `sigma_k`,
clipped at the table), so its top is in [z_top_low, z_top_high] (the z2 rule at both ends). The
soft fingers conform to whatever they close on, so a closing height grasps every height of the
range when the pads overlap the lowest top and the palm stays above the highest one:
- the whole range below h_c: primitive 1, as without sigma;
- the range straddles h_c (a flat or a low object): primitive 2 from the table, closing while
  lifting (the fingertips sweep along the table under a flat object and wrap a low one), raised
  only where the palm would meet the highest top: close = max(z1, z_top_high - finger_reach);
- the whole range at or above h_c: primitive 2 at close = max(z1, z_top_low - grip_depth), but
  not lower than z_top_high - finger_reach (the palm `finger_reach` above the fingertips); when
  that limit binds the lowest top overlaps the pads by less than grip_depth (said in `reason`).
With sigma = 0 every closing height equals the one without sigma.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from enum import IntEnum

from .geometry import GeometryError
from .height_fusion import fuse_height

Z2_RULES = ("paper", "predicted", "measured", "consistent", "fused")


class Primitive(IntEnum):
    FLAT = 1  # grasping flat / small objects: fingertips on the table, close while moving up
    NORMAL = 2  # grasping normal-sized objects: close at z2


PRIMITIVE_NAMES = {Primitive.FLAT: "flat_small", Primitive.NORMAL: "normal"}


@dataclass(frozen=True)
class HandConstants:
    """Constants of the soft hand (metres, world frame, fingertip heights above the table).

    z1: fingertip height for tight contact with the table (<= 0 presses into it).
    h_c: height threshold between the two primitives.
    grip_depth: how far below the object's top the fingertips close in primitive 2 (35 mm: a lying
      6-7 cm bottle at its equator).
    agree_tol: agreement tolerance of h* and h_m for the "consistent" rule.
    sigma_k: the plausible height range is h* +- sigma_k x h_sigma (dimensionless). Default 0: the
      sigma is reported but the choice ignores it. Measured (README Table I, session 5's FSG,
      120 trials): with sigma_k 2 the hand succeeded in 50 %, ignoring sigma in 87 %: the H head's
      sigma (33-84 mm on flat and opaque objects) is wider than its error, so the palm-clearance
      bound raised the closing height above flat objects. Session 16's two-trunk FSG, stereo closed
      loop: 53 % with sigma_k 2 against 68 % ignoring sigma (`fsg bench grasp --sigma-k 2`;
      docs/bench/ab_fsg_composite.md). Set it (FSG_EXECUTOR_HAND__SIGMA_K) for a model whose sigma
      is calibrated.
    finger_reach: how far below an object's top the palm lets the fingertips go. The soft gripper
      (fsg.sim.soft_gripper.SoftGripperParams) has its palm face 100.9 mm above the fingertips
      (8 mm slide + 50 + 40 mm finger links + 3 mm nail, leaning 0.05 rad inwards); 95 mm keeps
      6 mm between the palm and the highest plausible top.
    """

    z1: float = -0.004
    h_c: float = 0.015
    grip_depth: float = 0.035
    agree_tol: float = 0.015
    sigma_k: float = 0.0
    finger_reach: float = 0.095

    def __post_init__(self):
        for name in ("z1", "h_c", "grip_depth", "agree_tol", "sigma_k", "finger_reach"):
            v = getattr(self, name)
            if not math.isfinite(v):
                raise GeometryError(f"hand constant {name} must be finite, got {v}")
        if self.h_c <= 0:
            raise GeometryError(f"h_c must be > 0 m, got {self.h_c}")
        if self.grip_depth < 0 or self.agree_tol < 0 or self.sigma_k < 0:
            raise GeometryError("grip_depth, agree_tol and sigma_k must be >= 0")
        if self.finger_reach < self.grip_depth:
            raise GeometryError(f"finger_reach ({self.finger_reach} m) must be >= grip_depth ({self.grip_depth} m)")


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
                     rule: str = "paper", h_sigma: float | None = None) -> PrimitiveChoice:
    """Choose the primitive (Eq. 7) and its fingertip closing height.

    h_pred: predicted height h* (m above the table). h_meas: measured height h_m (m above the table)
    or None / NaN when the depth reading is missing. h_sigma: standard deviation of h* (m, >= 0);
    None / NaN: no uncertainty, the paper's choice; finite: the closing height that grasps the
    object over h* +- sigma_k h_sigma (module docstring).
    """
    if rule not in Z2_RULES:
        raise GeometryError(f"unknown z2 rule {rule!r}; expected one of {Z2_RULES}")
    if not _finite(h_pred):
        raise GeometryError(f"predicted height h* must be finite, got {h_pred}")
    if h_sigma is not None and not math.isnan(h_sigma):
        if not math.isfinite(h_sigma) or h_sigma < 0:
            raise GeometryError(f"height sigma must be finite and >= 0 m (or None / NaN), got {h_sigma}")
        return _select_uncertain(h_pred, h_meas if _finite(h_meas) else None, hand, rule, h_sigma)
    has_meas = _finite(h_meas)
    h_max = max(h_pred, h_meas) if has_meas else h_pred
    meas_txt = f"{h_meas * 1000:.1f} mm" if has_meas else "missing"
    if rule == "predicted":
        # This rule trusts only the network, for the selection as well.
        h_max = h_pred
    elif rule == "fused":
        h_max = fuse_height(h_pred, None, h_meas if has_meas else None).height_m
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


def _mm(x: float) -> str:
    return f"{x * 1000:.1f} mm"


def _overlap(top_lo: float, close: float) -> str:
    """How the pads meet an object as low as its lowest plausible top (m), for `reason`."""
    if top_lo >= close:
        return f"the pads overlap the lowest top {_mm(top_lo)} by {_mm(top_lo - close)}"
    return f"an object as low as {_mm(top_lo)} is missed ({_mm(close - top_lo)} under the fingertips)"


def _select_uncertain(h_pred: float, h_meas: float | None, hand: HandConstants, rule: str,
                      h_sigma: float) -> PrimitiveChoice:
    """select_primitive with a finite h_sigma (m): grasp over the plausible range h* +- k sigma."""
    k = hand.sigma_k
    lo, hi = max(min(h_pred, 0.0), h_pred - k * h_sigma), h_pred + k * h_sigma  # no lower than the table
    meas = h_meas if rule != "predicted" else None  # the selection's evidence, as without sigma
    sel_lo, sel_hi = (max(lo, meas), max(hi, meas)) if meas is not None else (lo, hi)
    if rule == "fused":  # the fused height at the range's ends selects
        sel = [fuse_height(h, h_sigma, h_meas).height_m for h in (lo, hi)]
        sel_lo, sel_hi = min(sel), max(sel)
    rng_txt = (f"h*={_mm(h_pred)} +- {k:g} x sigma {_mm(h_sigma)}: {_mm(lo)}..{_mm(hi)}, "
               f"h_m={_mm(h_meas) if h_meas is not None else 'missing'}")
    if sel_hi < hand.h_c:
        return PrimitiveChoice(
            Primitive.FLAT, hand.z1,
            f"{rng_txt}: below h_c={_mm(hand.h_c)} over the whole range: fingertips to z1={_mm(hand.z1)}, "
            f"close while lifting", True)
    # the z2 rule at the range's ends (and where "consistent" switches to h_m): lowest and highest top
    probes = [lo, h_pred, hi] + ([min(max(h_meas, lo), hi)] if h_meas is not None else [])
    tops = [z2_top(h, h_meas, hand, rule, h_sigma) for h in probes]
    top_lo, top_hi = min(tops), max(tops)
    palm = top_hi - hand.finger_reach  # lowest fingertip height that keeps the palm above the highest top
    if sel_lo < hand.h_c:
        close = max(hand.z1, palm)
        at_table = close <= hand.z1
        return PrimitiveChoice(
            Primitive.NORMAL, close,
            f"{rng_txt}: straddles h_c={_mm(hand.h_c)} (flat or low object): primitive 2 from the table, "
            + (f"fingertips to z1={_mm(hand.z1)}, close while lifting (palm clears tops up to "
               f"{_mm(hand.z1 + hand.finger_reach)}, highest top {_mm(top_hi)})" if at_table else
               f"raised to {_mm(close)} = highest top {_mm(top_hi)} - finger reach {_mm(hand.finger_reach)}, "
               f"{_overlap(top_lo, close)}"),
            at_table)
    grip = top_lo - hand.grip_depth
    close = max(hand.z1, grip, palm)
    at_table = close <= hand.z1
    why = (f"top {_mm(top_lo)}..{_mm(top_hi)} ({rule} rule): close {_mm(close)} above the table = max(z1 "
           f"{_mm(hand.z1)}, lowest top - grip depth {_mm(grip)}, highest top - finger reach {_mm(palm)})")
    if palm > max(hand.z1, grip):
        why += f"; the palm limits it: {_overlap(top_lo, close)} (grip depth {_mm(hand.grip_depth)})"
    return PrimitiveChoice(
        Primitive.NORMAL, close,
        f"{rng_txt}: >= h_c={_mm(hand.h_c)} over the whole range: {why}"
        + (" (at the table: close while lifting)" if at_table else ""),
        at_table)


def plain_choice(z_above_table_m: float, hand: HandConstants = HandConstants()) -> PrimitiveChoice:
    """The baselines' plain execution (no primitives): close `grip_depth` below the depth-derived
    grasp height `z_above_table_m` (m above the table), never below z1; z1 where it is not finite."""
    z = z_above_table_m
    close = max(hand.z1, z - hand.grip_depth) if math.isfinite(z) else hand.z1
    return PrimitiveChoice(Primitive.NORMAL, close, f"plain execution: close {close * 1000:.1f} mm above the table "
                           "(depth-derived height)", False)


def choose_primitive(h_pred: float, h_meas: float | None, hand: HandConstants = HandConstants(), *,
                     use_primitives: bool = True, rule: str = "paper", h_sigma: float | None = None,
                     z_above_table_m: float = math.nan) -> PrimitiveChoice:
    """The one primitive choice of a grasp plan: `select_primitive` (Eq. 7) with the primitives, else
    `plain_choice` at the depth-derived height. Heights in metres above the table."""
    if not use_primitives:
        return plain_choice(z_above_table_m, hand)
    return select_primitive(h_pred, h_meas, hand, rule=rule, h_sigma=h_sigma)


def z2_top(h_pred: float, h_meas: float | None, hand: HandConstants, rule: str = "paper",
           h_sigma: float | None = None) -> float:
    """Estimated height of the object's top at the grasp (m), by the chosen z2 rule; h_sigma (m, None
    or NaN: unknown) matters to the "fused" rule only."""
    if rule == "predicted" or h_meas is None or not math.isfinite(h_meas):
        return hand.z1 + h_pred
    if rule == "fused":
        fused = fuse_height(h_pred, h_sigma, h_meas)
        return fused.height_m if fused.source == "measured" else hand.z1 + h_pred
    if rule == "paper":
        return max(hand.z1 + h_pred, h_meas)
    if rule == "measured":
        return h_meas
    if rule == "consistent":
        return h_meas if abs(h_meas - h_pred) <= hand.agree_tol else hand.z1 + h_pred
    raise GeometryError(f"unknown z2 rule {rule!r}")
