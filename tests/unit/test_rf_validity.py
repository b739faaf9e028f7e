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
