"""Radius convergence on synthetic patterns whose answer is known analytically."""

from __future__ import annotations

import math

import numpy as np
import pytest

from raptar_twin.analysis.convergence import (
    MIN_COMMON_DIRECTIONS,
    convergence_figure,
    convergence_from_powers,
    radius_convergence,
)
from raptar_twin.records import PointRecord

RADII_M = [round(0.03 + 0.01 * i, 2) for i in range(13)]  # the 13-radius campaign's 3..15 cm
THETAS_DEG = (0.0, 20.0, 40.0, 60.0)
NEAR_FIELD_DB_M = 0.5  # the error term: -0.5 dB m * (theta / 60 deg) / r


def _directions():
    return [(0.0, 0.0)] + [(phi, theta) for theta in THETAS_DEG[1:]
                           for phi in np.arange(0.0, 360.0, 20.0)]


def _far_field_db(phi: float, theta: float) -> float:
    return 6.0 - 12.0 * (theta / 70.0) ** 2 + 0.8 * math.cos(math.radians(phi)) * theta / 60.0


def _pattern(radius_m: float) -> dict[tuple[float, float], float]:
    """Far field plus a near-field error that decays like 1/r and is 0 on boresight (the peak
    stays there at every radius: the error only lowers the off-axis directions)."""
    return {(phi, theta): _far_field_db(phi, theta) - 40.0
            - NEAR_FIELD_DB_M * (theta / 60.0) / radius_m for phi, theta in _directions()}


def test_a_one_over_r_near_field_error_converges_where_the_algebra_says():
    threshold_db = 0.5
    result = convergence_from_powers({r: _pattern(r) for r in RADII_M}, threshold_db)
    # Normalized difference of a step: c e(theta) (1/r_i - 1/r_i+1); its mean over the
    # directions uses mean e = (0 + 18 (1/3 + 2/3 + 1)) / 55.
    mean_e = sum(theta / 60.0 for _, theta in _directions()) / len(_directions())
    assert mean_e == pytest.approx(36 / 55)
    for step in result.steps:
        inverse = 1 / step.radius_from_m - 1 / step.radius_to_m
        assert step.directions == 55
        assert step.mae_db == pytest.approx(NEAR_FIELD_DB_M * mean_e * inverse, rel=1e-9)
        assert step.max_db == pytest.approx(NEAR_FIELD_DB_M * 1.0 * inverse, rel=1e-9)
    # MAE_i < t  <=>  r_i (r_i + dr) > c mean_e dr / t: the positive root is the crossing.
    k = NEAR_FIELD_DB_M * mean_e * 0.01 / threshold_db
    crossing_m = (-0.01 + math.sqrt(0.01 ** 2 + 4 * k)) / 2
    expected = min(r for r in RADII_M if r >= crossing_m)
    assert 0.07 < crossing_m < 0.08 and expected == 0.08
    assert result.convergence_radius_m == expected
    assert result.threshold_db == threshold_db
    # A tighter threshold moves the radius out, by the same algebra.
    tight = convergence_from_powers({r: _pattern(r) for r in RADII_M}, 0.2)
    k = NEAR_FIELD_DB_M * mean_e * 0.01 / 0.2
    crossing_m = (-0.01 + math.sqrt(0.01 ** 2 + 4 * k)) / 2
    assert tight.convergence_radius_m == min(r for r in RADII_M if r >= crossing_m) == 0.13


def test_a_level_offset_between_radii_is_no_change_of_shape():
    """Peak normalization: 1/r^2 spreading and a chain offset change nothing."""
    result = convergence_from_powers(
        {r: {d: v - 20 * math.log10(r) for d, v in _pattern(1e9).items()} for r in RADII_M})
    assert all(step.mae_db == pytest.approx(0.0, abs=1e-9) for step in result.steps)
    assert result.convergence_radius_m == RADII_M[0]


def test_a_late_change_means_not_converged_and_a_middle_one_moves_the_radius():
    powers = {r: _pattern(1e9) for r in RADII_M}
    bumped = dict(powers[RADII_M[-1]])
    bumped[(0.0, 60.0)] -= 40.0  # a 40 dB null in one direction at the last radius: MAE 40/55
    late = convergence_from_powers({**powers, RADII_M[-1]: bumped})
    assert late.steps[-1].mae_db == pytest.approx(40 / 55)
    assert late.convergence_radius_m is None
    middle = convergence_from_powers({**powers, 0.06: bumped})
    assert [s.below(0.5) for s in middle.steps][:4] == [True, True, False, False]
    assert middle.convergence_radius_m == 0.07


def test_only_common_directions_count_normalized_on_what_both_sampled():
    coarse = {(phi, theta): -30.0 - theta / 10 for theta in (0.0, 60.0)
              for phi in np.arange(0.0, 360.0, 20.0)}
    fine = {(phi, theta): -30.0 - theta / 10 for theta in (0.0, 15.0, 30.0, 45.0, 60.0)
            for phi in np.arange(0.0, 360.0, 15.0)}
    fine[(15.0, 15.0)] = 0.0  # a peak the coarse grid never sampled does not count
    result = convergence_from_powers({0.04: coarse, 0.05: fine})
    (step,) = result.steps
    assert step.directions == 2 * 6  # phi multiples of 60 on theta 0 and 60
    assert step.mae_db == pytest.approx(0.0) and step.max_db == pytest.approx(0.0)


def test_too_few_common_directions_cannot_show_convergence():
    few = {(0.0, 0.0): -30.0, (0.0, 20.0): -31.0}
    assert MIN_COMMON_DIRECTIONS > len(few)
    result = convergence_from_powers({0.05: few, 0.06: dict(few)})
    assert result.steps[0].mae_db is None and not result.steps[0].below(10.0)
    assert result.convergence_radius_m is None


def test_single_radius_and_bad_thresholds():
    assert convergence_from_powers({0.05: _pattern(0.05)}) is None
    for bad in (0.0, -1.0, math.nan, math.inf):
        with pytest.raises(ValueError, match="threshold"):
            convergence_from_powers({r: _pattern(r) for r in RADII_M}, bad)


def _records():
    records = []
    for r in RADII_M:
        for phi, theta in _directions():
            records.append(PointRecord(index=len(records), phi_deg=phi, theta_deg=theta,
                                       radius_m=r, status="measured",
                                       power_dbm=_pattern(r)[(phi, theta)], valid=True))
    return records


def test_from_records_only_valid_measurements_count():
    records = _records()
    assert radius_convergence(records).convergence_radius_m == 0.08
    # The boresight reading at 15 cm replaced by an invalid one: that direction drops out
    # of the last step, whose MAE then averages over 54 directions.
    last = next(r for r in records if r.radius_m == 0.15 and r.theta_deg == 0.0)
    invalid = PointRecord(index=last.index, phi_deg=0.0, theta_deg=0.0, radius_m=0.15,
                          status="invalid", power_dbm=-200.0, valid=False,
                          reason="below the link-budget bounds")
    result = radius_convergence([*records, invalid])
    assert result.steps[-1].directions == 54
    assert radius_convergence(records[:55]) is None  # one radius


def test_the_figure_marks_threshold_and_converged_range():
    result = radius_convergence(_records())
    fig = convergence_figure(result)
    (ax,) = fig.axes
    assert "converged from r = 8 cm" in ax.get_title()
    mae_line = ax.get_lines()[0]
    assert list(mae_line.get_xdata()) == pytest.approx([r * 100 for r in RADII_M[:-1]])
    assert list(mae_line.get_ydata()) == pytest.approx([s.mae_db for s in result.steps])
    labels = [t.get_text() for t in ax.get_legend().get_texts()]
    assert "threshold 0.5 dB (on the MAE)" in labels and "converged" in labels
