"""fsg.height_fusion: h_m where it agrees with h*, h* where the sensor saw through or past the object."""

import math

import pytest
from fsg.height_fusion import MEAS_SIGMA_M, fuse_height


def test_an_agreeing_reading_dominates_and_narrows_the_spread():
    f = fuse_height(0.060, 0.020, 0.052)  # opaque box: h* 60 +- 20 mm, depth says 52 mm
    assert f.source == "measured"
    assert 0.052 < f.height_m < 0.053  # inverse-variance mean, almost h_m
    assert f.sigma_m < MEAS_SIGMA_M


def test_a_reading_through_glass_is_ignored():
    f = fuse_height(0.090, 0.020, 0.002)  # glass: the depth sees the table through it
    assert (f.height_m, f.sigma_m, f.source) == (0.090, 0.020, "predicted")


def test_the_tolerance_is_the_larger_of_10_mm_and_one_sigma():
    assert fuse_height(0.030, 0.002, 0.039).source == "measured"  # 9 mm off, sigma tiny: 10 mm rule
    assert fuse_height(0.030, 0.002, 0.042).source == "predicted"
    assert fuse_height(0.100, 0.040, 0.065).source == "measured"  # 35 mm off, within 1 sigma
    assert fuse_height(0.100, 0.040, 0.055).source == "predicted"


def test_missing_pieces():
    assert fuse_height(0.05, None, float("nan")).source == "predicted"
    assert fuse_height(0.05, 0.01, None).height_m == 0.05
    f = fuse_height(0.05, None, 0.045)  # no sigma (a baseline's h* is h_m anyway): the reading
    assert (f.height_m, f.source) == (0.045, "measured")
    assert math.isnan(fuse_height(0.05, float("nan"), None).sigma_m)
    with pytest.raises(ValueError, match="finite"):
        fuse_height(float("nan"), 0.01, 0.05)
