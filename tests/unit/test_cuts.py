"""cuts.py: principal-plane cuts, -3 dB beamwidth and peak direction on synthetic patterns
whose beamwidths and peaks are known in closed form."""

from __future__ import annotations

import math

import numpy as np
import pytest

from raptar_twin.analysis.cuts import (
    beam_edges_deg,
    beam_summary,
    beamwidth_deg,
    direction_error_deg,
    peak_angle_deg,
    peak_direction,
    principal_cut,
    refined_peak_direction,
    ring_value_at,
)


def sphere(theta_step_deg: float, phi_step_deg: float, theta_max_deg: float = 60.0):
    """Flat (phi, theta) samples of a hemisphere cap, full rings (the pole included)."""
    thetas = np.arange(0.0, theta_max_deg + 1e-9, theta_step_deg)
    phis = np.arange(0.0, 360.0, phi_step_deg)
    t, p = np.meshgrid(thetas, phis)
    return p.ravel(), t.ravel()


def cos_n_db(phi_deg, theta_deg, n: float, offset_db: float = 0.0):
    """cos^n(theta) in dB: -3 dB at theta = arccos(10 ** (-0.3 / n))."""
    return offset_db + 10.0 * n * np.log10(np.cos(np.radians(theta_deg)))


def cos_n_beamwidth_deg(n: float) -> float:
    # -3 dB exactly (a factor 10 ** -0.3, not 0.5: that is -3.01 dB, 0.05 deg wider at n = 4)
    return 2.0 * math.degrees(math.acos(10.0 ** (-0.3 / n)))


def gaussian_db(phi_deg, theta_deg, bw_e_deg: float, bw_h_deg: float,
                squint_e_deg: float = 0.0, offset_db: float = 0.0):
    """A beam parabolic in dB over the direction cosines (u, v) ~ signed angles in the two
    principal planes: exactly -3 dB at half the given widths either side of the squinted peak
    in each plane (the E-plane cut is phi = 0/180, along u)."""
    t, p = np.radians(theta_deg), np.radians(phi_deg)
    u = np.degrees(np.arcsin(np.sin(t) * np.cos(p)))  # angle in the x-z plane
    v = np.degrees(np.arcsin(np.sin(t) * np.sin(p)))  # angle in the y-z plane
    return offset_db - 3.0 * (((u - squint_e_deg) / (bw_e_deg / 2.0)) ** 2
                              + (v / (bw_h_deg / 2.0)) ** 2)


@pytest.mark.parametrize("n", [4.0, 10.0, 30.0])
def test_cos_n_beamwidth_in_both_planes_independent_of_the_absolute_level(n):
    phi, theta = sphere(0.1, 90.0)
    expected = cos_n_beamwidth_deg(n)
    for offset in (0.0, -37.5):
        power = cos_n_db(phi, theta, n, offset)
        for phi_cut in (0.0, 90.0):
            cut = principal_cut(phi, theta, power, phi_cut)
            assert not cut.interpolated
            assert cut.angle_deg[0] == pytest.approx(-60.0)
            assert cut.angle_deg[-1] == pytest.approx(60.0)
            assert beamwidth_deg(cut.angle_deg, cut.power_db) == pytest.approx(expected, abs=0.01)
            left, right = beam_edges_deg(cut.angle_deg, cut.power_db)
            assert left == pytest.approx(-expected / 2, abs=0.005)
            assert right == pytest.approx(expected / 2, abs=0.005)


def test_coarse_samples_interpolate_the_crossing_between_the_two_bracketing_samples():
    # Four samples, -3 dB crossed half-way between 10 and 20 on the right and a quarter of the
    # way from -10 to -20 on the left: an off-by-one sample pick or no interpolation misses.
    angle = [-20.0, -10.0, 0.0, 10.0, 20.0]
    power = [-7.0, -1.0, 0.0, -2.0, -4.0]
    left, right = beam_edges_deg(angle, power)
    assert left == pytest.approx(-10.0 - 10.0 * (2.0 / 6.0))
    assert right == pytest.approx(15.0)
    assert beamwidth_deg(angle, power) == pytest.approx(15.0 + 10.0 + 10.0 / 3.0)
    # The level is 3 dB below the cut's own maximum, not below 0 dB.
    assert beamwidth_deg(angle, np.array(power) - 20.0) == pytest.approx(28.333333333)


def test_elliptical_squinted_beam_gives_each_plane_its_width_and_the_e_plane_its_squint():
    phi, theta = sphere(0.25, 90.0)
    power = gaussian_db(phi, theta, bw_e_deg=24.0, bw_h_deg=40.0, squint_e_deg=-8.0,
                        offset_db=-30.0)
    summary = beam_summary(phi, theta, power)
    assert summary.e_beamwidth_deg == pytest.approx(24.0, abs=0.05)
    assert summary.h_beamwidth_deg == pytest.approx(40.0, abs=0.05)
    # Squint toward -x: the peak is on the phi = 180 half-plane, a negative E-plane angle.
    assert summary.e_peak_deg == pytest.approx(-8.0, abs=0.01)
    assert summary.peak_phi_deg == pytest.approx(180.0)
    assert summary.peak_theta_deg == pytest.approx(8.0)
    assert summary.peak_db == pytest.approx(-30.0, abs=1e-3)


def test_peak_angle_refines_a_coarse_grid_to_the_vertex():
    phi, theta = sphere(10.0, 20.0)
    power = gaussian_db(phi, theta, bw_e_deg=30.0, bw_h_deg=30.0, squint_e_deg=7.0)
    e = principal_cut(phi, theta, power, 0.0)
    np.testing.assert_allclose(e.angle_deg, np.arange(-60.0, 60.1, 10.0))
    # The largest sample sits at +10; the E-plane cut is exactly a parabola in dB, so the
    # vertex through its three largest samples is the squint.
    assert e.angle_deg[np.argmax(e.power_db)] == pytest.approx(10.0)
    assert peak_angle_deg(e.angle_deg, e.power_db) == pytest.approx(7.0, abs=1e-9)
    # At an end of the cut there is nothing to refine with.
    assert peak_angle_deg([0.0, 10.0, 20.0], [-3.0, -2.0, -1.0]) == 20.0
    assert peak_angle_deg([0.0, 10.0, 20.0], [-1.0, -1.0, -1.0]) == 0.0


def test_pole_joins_both_half_planes_once_as_their_mean():
    phi, theta = sphere(20.0, 90.0)
    power = np.where(theta == 0.0, np.where(phi == 0.0, -1.0, np.where(phi == 180.0, -3.0,
                                                                          -9.0)), -10.0)
    cut = principal_cut(phi, theta, power, 0.0)
    assert list(cut.angle_deg).count(0.0) == 1
    np.testing.assert_allclose(cut.angle_deg, [-60, -40, -20, 0, 20, 40, 60])
    assert cut.power_db[3] == pytest.approx(-2.0)  # (phi 0, phi 180) at the pole, not phi 90
    assert cut.power_db[3] != pytest.approx(-9.0)


def test_signed_angles_put_phi_plus_180_at_negative_theta():
    phi, theta = sphere(20.0, 90.0)
    power = np.where(phi == 180.0, -theta / 10.0, np.where(phi == 0.0, -theta, -99.0))
    cut = principal_cut(phi, theta, power, 0.0)
    by_angle = dict(zip(cut.angle_deg.tolist(), cut.power_db.tolist()))
    assert by_angle[-40.0] == pytest.approx(-4.0)
    assert by_angle[40.0] == pytest.approx(-40.0)


def test_ring_value_interpolates_along_phi_prefers_a_sample_and_refuses_wide_gaps():
    phis = np.arange(0.0, 360.0, 20.0)
    power = -np.abs(phis - 180.0) / 10.0  # linear in phi either side of 180
    value, interpolated = ring_value_at(phis, power, 90.0)
    assert interpolated and value == pytest.approx(-9.0)  # midway between 80 (-10) and 100 (-8)
    assert ring_value_at(phis, power, 100.0) == (pytest.approx(-8.0), False)
    # Across 360 -> 0: 350 lies between 340 and 0.
    value, _ = ring_value_at(phis, power, 350.0)
    assert value == pytest.approx((power[-1] + power[0]) / 2.0)
    # One missing sample is bridged; three are not.
    gone_one = phis != 80.0
    assert ring_value_at(phis[gone_one], power[gone_one], 90.0)[0] == pytest.approx(-9.0)
    gone_three = ~np.isin(phis, (60.0, 80.0, 100.0))
    assert ring_value_at(phis[gone_three], power[gone_three], 90.0) is None


def test_h_plane_of_a_20_deg_phi_grid_is_interpolated_and_says_so():
    phi, theta = sphere(20.0, 20.0)
    power = cos_n_db(phi, theta, 6.0)
    assert not principal_cut(phi, theta, power, 0.0).interpolated
    h = principal_cut(phi, theta, power, 90.0)
    assert h.interpolated
    np.testing.assert_allclose(h.power_db, cos_n_db(0.0, np.abs(h.angle_deg), 6.0))


def test_a_beam_wider_than_the_span_has_no_beamwidth():
    phi, theta = sphere(1.0, 90.0, theta_max_deg=20.0)
    power = cos_n_db(phi, theta, 2.0)  # -3 dB at 45 deg, beyond the 20 deg cap
    summary = beam_summary(phi, theta, power)
    assert summary.e_beamwidth_deg is None and summary.h_beamwidth_deg is None
    assert beam_edges_deg([], []) == (None, None)
    assert beam_summary([], [], []).peak_theta_deg is None


def test_peak_direction_ignores_missing_samples():
    phi = np.array([0.0, 90.0, 180.0, 270.0])
    theta = np.array([10.0, 10.0, 10.0, 10.0])
    power = np.array([-5.0, np.nan, -2.0, -7.0])
    assert peak_direction(phi, theta, power) == (180.0, 10.0, -2.0)
    assert peak_direction(phi[1:2], theta[1:2], power[1:2]) is None


def test_direction_error_is_the_great_circle_angle():
    assert direction_error_deg(0.0, 10.0, 180.0, 10.0) == pytest.approx(20.0)
    assert direction_error_deg(0.0, 0.0, 123.0, 0.0) == pytest.approx(0.0, abs=1e-6)
    assert direction_error_deg(0.0, 90.0, 90.0, 90.0) == pytest.approx(90.0)
    assert direction_error_deg(350.0, 30.0, 10.0, 30.0) == pytest.approx(
        2 * math.degrees(math.asin(math.sin(math.radians(30.0)) * math.sin(math.radians(10.0)))))


def test_refined_peak_direction_recovers_a_squint_between_the_grid_lines():
    phi, theta = sphere(10.0, 20.0)
    # Parabolic in dB along the E-plane and across it: exact on the meridian and the ring.
    power = gaussian_db(phi, theta, bw_e_deg=30.0, bw_h_deg=30.0, squint_e_deg=7.0)
    assert peak_direction(phi, theta, power)[:2] == (0.0, 10.0)
    assert refined_peak_direction(phi, theta, power) == pytest.approx((0.0, 7.0), abs=1e-9)
    # Squinted toward phi = 180 by less than the first ring: across the pole.
    power = gaussian_db(phi, theta, bw_e_deg=30.0, bw_h_deg=30.0, squint_e_deg=-3.0)
    assert refined_peak_direction(phi, theta, power) == pytest.approx((180.0, 3.0), abs=1e-9)
    assert beam_summary(phi, theta, power).refined_peak_theta_deg == pytest.approx(3.0)


def test_refined_peak_direction_moves_an_off_plane_beam_toward_its_true_direction():
    phi, theta = sphere(10.0, 20.0)
    truth = (50.0, 25.0)
    power = -0.01 * np.array([direction_error_deg(p, t, *truth) for p, t in zip(phi, theta)]) ** 2
    sample = peak_direction(phi, theta, power)[:2]
    refined = refined_peak_direction(phi, theta, power)
    assert direction_error_deg(*sample, *truth) > 5.0
    assert direction_error_deg(*refined, *truth) < direction_error_deg(*sample, *truth) / 3.0
    # On the pole the direction is the pole, whatever phi the largest sample had.
    flat = cos_n_db(phi, theta, 8.0)
    assert refined_peak_direction(phi, theta, flat)[1] == 0.0
    assert refined_peak_direction([], [], []) is None
