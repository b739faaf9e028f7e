"""Validity check of a measured power against link-budget bounds."""

from __future__ import annotations

import math

import pytest

from raptar_twin.rf.validity import check_power


def test_in_range_power_is_valid():
    assert check_power(-30.0, -60.0, -10.0) == (True, None)
    assert check_power(-60.0, -60.0, -10.0).valid  # bounds are inclusive


@pytest.mark.parametrize("power,word", [(-75.0, "below"), (5.0, "above"), (math.nan, "not finite"),
                                        (math.inf, "not finite"), ("x", "not a number")])
def test_out_of_range_power_is_flagged_with_a_reason(power, word):
    valid, reason = check_power(power, -60.0, -10.0)
    assert valid is False
    assert word in reason


def test_inverted_bounds_are_a_programming_error():
    with pytest.raises(ValueError):
        check_power(-30.0, -10.0, -60.0)


def test_equal_bounds_are_a_programming_error():
    with pytest.raises(ValueError, match=r"^lower_dbm \(-30.0\) must be below upper_dbm \(-30.0\)$"):
        check_power(-30.0, -30.0, -30.0)


def test_power_exactly_at_either_bound_is_valid():
    assert check_power(-10.0, -60.0, -10.0) == (True, None)
    assert check_power(-60.0, -60.0, -10.0) == (True, None)


def test_power_just_outside_the_bounds_is_invalid():
    assert check_power(-9.99, -60.0, -10.0).valid is False
    assert check_power(-60.01, -60.0, -10.0).valid is False
