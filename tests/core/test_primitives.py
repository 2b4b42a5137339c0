"""Primitive selection (Eq. 7) and closing heights, at and around h_c."""

import math

import pytest
from fsg.geometry import GeometryError
from fsg.primitives import HandConstants, Primitive, PrimitiveChoice, select_primitive, z2_top
from hypothesis import given
from hypothesis import strategies as st

HAND = HandConstants(z1=-0.004, h_c=0.015, grip_depth=0.025, sigma_k=2.0)  # the sigma policy on (default 0: off)


def test_flat_below_threshold():
    c = select_primitive(0.004, 0.002, HAND)
    assert c.primitive == Primitive.FLAT and c.close_height == HAND.z1 and c.close_while_lifting
    assert "h_c" in c.reason


def test_threshold_is_exclusive():
    assert select_primitive(0.015, 0.0, HAND).primitive == Primitive.NORMAL  # max >= h_c
    assert select_primitive(0.0149999, 0.0, HAND).primitive == Primitive.FLAT
    # the measured height alone can push it over the threshold (max of both)
    assert select_primitive(0.005, 0.02, HAND).primitive == Primitive.NORMAL


@given(st.floats(0.0, 0.3), st.floats(0.0, 0.3))
def test_selection_matches_eq7(h_pred, h_meas):
    c = select_primitive(h_pred, h_meas, HAND)
    expected = Primitive.FLAT if max(h_pred, h_meas) < HAND.h_c else Primitive.NORMAL
    assert c.primitive == expected
    assert c.close_height >= HAND.z1  # never below the table-contact height
    if expected == Primitive.NORMAL:
        top = max(HAND.z1 + h_pred, h_meas)  # paper's z2 rule in the world frame
        assert c.close_height == pytest.approx(max(HAND.z1, top - HAND.grip_depth))


def test_low_normal_objects_close_while_lifting_at_the_table():
    # top under z1 + grip_depth: the closing height is clipped to z1 (fingertips on the table)
    low = select_primitive(0.018, 0.017, HAND)
    assert low.primitive == Primitive.NORMAL and low.close_height == HAND.z1
    assert low.close_while_lifting and "close while lifting" in low.reason
    tall = select_primitive(0.08, 0.08, HAND)
    assert tall.close_height > HAND.z1 and not tall.close_while_lifting


@given(st.floats(0.0, 0.3), st.floats(0.0, 0.3))
def test_close_while_lifting_exactly_when_the_fingertips_reach_z1(h_pred, h_meas):
    c = select_primitive(h_pred, h_meas, HAND)
    assert c.close_while_lifting == (c.close_height <= HAND.z1)


def test_missing_measurement_uses_prediction():
    c = select_primitive(0.08, None, HAND)
    assert c.primitive == Primitive.NORMAL
    assert c.close_height == pytest.approx(HAND.z1 + 0.08 - HAND.grip_depth)
    assert "missing" in c.reason
    assert select_primitive(0.005, float("nan"), HAND).primitive == Primitive.FLAT


def test_rules():
    # specular spike: measured says 30 cm, network says 6 cm
    assert z2_top(0.06, 0.30, HAND, "paper") == pytest.approx(0.30)
    assert z2_top(0.06, 0.30, HAND, "predicted") == pytest.approx(0.056)
    assert z2_top(0.06, 0.30, HAND, "consistent") == pytest.approx(0.056)
    assert z2_top(0.06, 0.065, HAND, "consistent") == pytest.approx(0.065)
    assert z2_top(0.06, 0.065, HAND, "measured") == pytest.approx(0.065)


def test_fused_rule_takes_the_reading_only_where_it_agrees_with_h_star():
    # agreeing reading (within max(10 mm, 1 sigma)): the top is (almost) h_m, not max(z1 + h*, h_m)
    assert z2_top(0.060, 0.066, HAND, "fused") == pytest.approx(0.066)
    assert z2_top(0.060, 0.066, HAND, "fused", 0.020) == pytest.approx(0.066, abs=0.001)
    # a specular spike or the table seen through glass: h* alone (with z1 as the other rules)
    assert z2_top(0.060, 0.300, HAND, "fused") == pytest.approx(0.056)
    assert z2_top(0.060, 0.001, HAND, "fused") == pytest.approx(0.056)
    # a wide sigma widens the agreement: 30 mm apart agree under sigma 40 mm
    assert z2_top(0.060, 0.030, HAND, "fused") == pytest.approx(0.056)
    assert z2_top(0.060, 0.030, HAND, "fused", 0.040) == pytest.approx(0.030, abs=0.001)
    assert z2_top(0.060, None, HAND, "fused") == pytest.approx(0.056)


def test_fused_rule_selects_by_the_fused_height():
    # a reading through glass (h_m 2 mm) and h* 60 mm: the paper's max says normal, so does fused
    assert select_primitive(0.060, 0.002, HAND, "fused").primitive == Primitive.NORMAL
    # h* 20 mm (over h_c) but an agreeing flat reading of 12 mm: fused 12 mm < h_c, primitive 1;
    # the paper's max(h*, h_m) = 20 mm takes primitive 2
    assert select_primitive(0.020, 0.012, HAND, "paper").primitive == Primitive.NORMAL
    c = select_primitive(0.020, 0.012, HAND, "fused")
    assert c.primitive == Primitive.FLAT and c.close_while_lifting
    # with sigma and the policy off (sigma_k 0), the same; with sigma_k 2 the range 10..30 mm straddles h_c
    off = HandConstants(z1=HAND.z1, h_c=HAND.h_c, grip_depth=HAND.grip_depth)
    assert select_primitive(0.020, 0.012, off, "fused", h_sigma=0.005).primitive == Primitive.FLAT
    wide = select_primitive(0.020, 0.012, HAND, "fused", h_sigma=0.005)
    assert wide.primitive == Primitive.NORMAL and wide.close_while_lifting and "straddles" in wide.reason


def test_bad_inputs():
    with pytest.raises(GeometryError):
        select_primitive(float("nan"), 0.0, HAND)
    with pytest.raises(GeometryError):
        select_primitive(0.01, 0.0, HAND, rule="bogus")
    with pytest.raises(GeometryError):
        HandConstants(h_c=0.0)
    with pytest.raises(GeometryError):
        HandConstants(z1=math.inf)


# ---------------------------------------------------------------- height with uncertainty (h_sigma)

RULES = st.sampled_from(["paper", "predicted", "measured", "consistent", "fused"])
MM = 0.001


@given(st.floats(0.0, 0.3), st.one_of(st.none(), st.floats(0.0, 0.3)), RULES)
def test_without_sigma_the_choice_is_todays(h_pred, h_meas, rule):
    today = select_primitive(h_pred, h_meas, HAND, rule)
    assert select_primitive(h_pred, h_meas, HAND, rule, h_sigma=None) == today
    assert select_primitive(h_pred, h_meas, HAND, rule, h_sigma=float("nan")) == today


@given(st.floats(0.0, 0.3), st.one_of(st.none(), st.floats(0.0, 0.3)), RULES)
def test_zero_sigma_closes_where_today_does(h_pred, h_meas, rule):
    today = select_primitive(h_pred, h_meas, HAND, rule)
    c = select_primitive(h_pred, h_meas, HAND, rule, h_sigma=0.0)
    assert (c.primitive, c.close_while_lifting) == (today.primitive, today.close_while_lifting)
    assert c.close_height == pytest.approx(today.close_height, abs=1e-12)


@given(st.floats(0.0, 0.3), st.one_of(st.none(), st.floats(0.0, 0.3)), st.floats(0.0, 0.1), RULES)
def test_uncertain_choice_keeps_the_palm_above_the_highest_top(h_pred, h_meas, sigma, rule):
    c = select_primitive(h_pred, h_meas, HAND, rule, h_sigma=sigma)
    assert c.close_height >= HAND.z1 and c.close_while_lifting == (c.close_height <= HAND.z1)
    hi = h_pred + HAND.sigma_k * sigma
    top_hi = z2_top(hi, h_meas, HAND, rule, sigma)
    if c.primitive == Primitive.NORMAL:
        assert c.close_height >= top_hi - HAND.finger_reach - 1e-12
    assert "sigma" in c.reason


def test_uncertain_flat_range_is_primitive_1():
    # h* 4 mm +- 2 x 2 mm: at most 8 mm < h_c 15 mm
    c = select_primitive(0.004, 0.002, HAND, h_sigma=0.002)
    assert c == PrimitiveChoice(Primitive.FLAT, HAND.z1, c.reason, True)
    assert "0.0 mm..8.0 mm" in c.reason and "below h_c=15.0 mm over the whole range" in c.reason


def test_range_straddling_h_c_closes_from_the_table_while_lifting():
    # h* 12 mm +- 2 x 8 mm = 0..28 mm straddles h_c: without sigma primitive 1, now primitive 2 at z1
    assert select_primitive(0.012, 0.010, HAND).primitive == Primitive.FLAT
    c = select_primitive(0.012, 0.010, HAND, h_sigma=0.008)
    assert c.primitive == Primitive.NORMAL and c.close_height == HAND.z1 and c.close_while_lifting
    assert "0.0 mm..28.0 mm" in c.reason and "straddles h_c=15.0 mm" in c.reason
    assert "close while lifting" in c.reason and "highest top 24.0 mm" in c.reason
    # ... and a low object without a depth reading whose range reaches under h_c: today 11 mm, now z1
    assert select_primitive(0.040, None, HAND).close_height == pytest.approx(HAND.z1 + 0.040 - HAND.grip_depth)
    low = select_primitive(0.040, None, HAND, h_sigma=0.015)
    assert low.close_height == HAND.z1 and low.close_while_lifting and "10.0 mm..70.0 mm" in low.reason


def test_straddling_range_taller_than_the_fingers_is_raised_for_the_palm():
    # h* 60 mm +- 2 x 40 mm, no depth reading: 0..140 mm; the palm must clear a 136 mm top
    c = select_primitive(0.060, None, HAND, h_sigma=0.040)
    assert c.primitive == Primitive.NORMAL and not c.close_while_lifting
    assert c.close_height == pytest.approx(HAND.z1 + 0.140 - HAND.finger_reach)
    assert "raised to 41.0 mm" in c.reason and "missed" in c.reason


def test_uncertain_normal_object_closes_grip_depth_below_its_lowest_top():
    # h* 50 mm +- 2 x 20 mm, h_m 40 mm: top 40..86 mm (paper rule), close 40 - 25 = 15 mm
    today = select_primitive(0.050, 0.040, HAND)
    c = select_primitive(0.050, 0.040, HAND, h_sigma=0.020)
    assert c.primitive == Primitive.NORMAL and not c.close_while_lifting
    assert c.close_height == pytest.approx(0.040 - HAND.grip_depth)
    assert c.close_height < today.close_height
    assert "top 40.0 mm..86.0 mm (paper rule)" in c.reason and "close 15.0 mm above the table" in c.reason
    # predicted rule: the top follows h* alone; 50 +- 2 x 10 mm: top 26..66 mm, close 1 mm
    p = select_primitive(0.050, 0.040, HAND, "predicted", h_sigma=0.010)
    assert p.close_height == pytest.approx(HAND.z1 + 0.030 - HAND.grip_depth)
    # low lowest top: at the table, close while lifting as without sigma
    low = select_primitive(0.030, None, HAND, h_sigma=0.003)  # top 20..32 mm, 20 - 25 mm < z1
    assert low.close_height == HAND.z1 and low.close_while_lifting and "at the table" in low.reason


def test_palm_limits_a_wide_range_on_a_tall_object():
    # h* 200 mm +- 2 x 60 mm: top 200..316 mm; grip depth would close at 175 mm, the palm needs 221 mm
    c = select_primitive(0.200, 0.200, HAND, h_sigma=0.060)
    assert c.close_height == pytest.approx(0.316 - HAND.finger_reach)
    assert "the palm limits it" in c.reason and "missed" in c.reason
    # 120 mm +- 2 x 20 mm: top 120..156 mm, close 95 mm; the pads overlap the lowest top by 25 mm
    c = select_primitive(0.120, 0.120, HAND, h_sigma=0.020)
    assert c.close_height == pytest.approx(0.120 - HAND.grip_depth) and "palm" not in c.reason


def test_consistent_rule_sees_the_measurement_inside_the_range():
    # h* 60 mm +- 2 x 10 mm: at 40 mm h_m 75 mm disagrees (top z1 + 40 mm), from 60 mm on it agrees
    # (top 75 mm): the range of tops is 36..75 mm
    c = select_primitive(0.060, 0.075, HAND, "consistent", h_sigma=0.010)
    assert c.close_height == pytest.approx(HAND.z1 + 0.040 - HAND.grip_depth)
    assert "top 36.0 mm..75.0 mm (consistent rule)" in c.reason


def test_bad_sigma_and_hand_constants():
    for bad in (-0.001, math.inf):
        with pytest.raises(GeometryError, match="sigma"):
            select_primitive(0.05, 0.05, HAND, h_sigma=bad)
    with pytest.raises(GeometryError, match="finger_reach"):
        HandConstants(grip_depth=0.05, finger_reach=0.04)
    with pytest.raises(GeometryError):
        HandConstants(sigma_k=-1.0)


def test_finger_reach_follows_the_soft_gripper_geometry():
    pytest.importorskip("pybullet")
    from fsg.sim.soft_gripper import SoftGripperParams

    P = SoftGripperParams()
    palm_to_tips = P.slider_height + P.finger_length * math.cos(P.proximal_rest)  # palm face -> fingertips
    assert palm_to_tips == pytest.approx(0.1009, abs=2e-4)
    assert 0.0 < palm_to_tips - HandConstants().finger_reach <= 0.01  # a few mm of palm clearance
