"""Primitive selection (Eq. 7) and closing heights, at and around h_c."""

import math

import pytest
from fsg.geometry import GeometryError
from fsg.primitives import HandConstants, Primitive, select_primitive, z2_top
from hypothesis import given
from hypothesis import strategies as st

HAND = HandConstants(z1=-0.004, h_c=0.015, grip_depth=0.025)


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


def test_bad_inputs():
    with pytest.raises(GeometryError):
        select_primitive(float("nan"), 0.0, HAND)
    with pytest.raises(GeometryError):
        select_primitive(0.01, 0.0, HAND, rule="bogus")
    with pytest.raises(GeometryError):
        HandConstants(h_c=0.0)
    with pytest.raises(GeometryError):
        HandConstants(z1=math.inf)
