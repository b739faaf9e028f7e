"""Pattern lookup: exact at table nodes, periodic in phi, built-in DUT and horn shapes."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from raptar_twin.rf import DutPattern, HornPattern, RfConfig, TablePattern
from raptar_twin.rf.patterns import HORN_PATTERN_FLOOR_DB, sample_pattern

NODE_TOL_DB = 1e-9
HPBW_TOL_DEG = 0.5


def random_table(seed: int = 0, n_theta: int = 19, n_phi: int = 24) -> TablePattern:
    rng = np.random.default_rng(seed)
    theta = np.linspace(0.0, 180.0, n_theta)
    phi = np.arange(n_phi) * 360.0 / n_phi
    return TablePattern(theta, phi, rng.uniform(-30.0, 10.0, (n_theta, n_phi)))


def test_interpolation_is_exact_at_every_table_node():
    table = random_table()
    T, P = np.meshgrid(np.radians(table.theta_deg), np.radians(table.phi_deg), indexing="ij")
    assert np.max(np.abs(table.gain_dbi(T, P) - table.gain_dbi_grid)) < NODE_TOL_DB


@settings(max_examples=50, deadline=None)
@given(st.floats(0.0, 180.0), st.floats(-720.0, 720.0))
def test_interpolation_stays_within_the_surrounding_nodes(theta_deg, phi_deg):
    table = random_table(3)
    g = float(table.gain_dbi(math.radians(theta_deg), math.radians(phi_deg)))
    i = min(np.searchsorted(table.theta_deg, theta_deg, side="right") - 1, table.theta_deg.size - 2)
    p = phi_deg % 360.0
    j = int(p // 15.0) % 24
    cell = table.gain_dbi_grid[np.ix_([i, i + 1], [j, (j + 1) % 24])]
    assert cell.min() - 1e-9 <= g <= cell.max() + 1e-9


def test_phi_is_periodic_and_midpoints_are_linear():
    table = random_table(1)
    g = table.gain_dbi_grid
    # across the 345 -> 360 = 0 seam the interpolation uses the phi = 0 column
    mid = float(table.gain_dbi(math.radians(table.theta_deg[4]), math.radians(352.5)))
    assert mid == pytest.approx((g[4, -1] + g[4, 0]) / 2, abs=NODE_TOL_DB)
    assert float(table.gain_dbi(math.radians(40.0), math.radians(-15.0))) == pytest.approx(
        float(table.gain_dbi(math.radians(40.0), math.radians(345.0))), abs=NODE_TOL_DB)


def test_theta_outside_the_table_uses_its_minimum():
    hemi = TablePattern(np.array([0.0, 45.0, 90.0]), np.array([0.0, 180.0]),
                        np.array([[5.0, 5.0], [2.0, 1.0], [-4.0, -6.0]]))
    assert float(hemi.gain_dbi(math.radians(120.0), 0.0)) == -6.0


def test_rotationally_symmetric_table_with_one_phi_column():
    sym = TablePattern(np.array([0.0, 90.0, 180.0]), np.array([0.0]), np.array([[3.0], [-3.0], [-20.0]]))
    assert float(sym.gain_dbi(math.radians(45.0), 1.234)) == pytest.approx(0.0, abs=NODE_TOL_DB)


def test_from_samples_rejects_incomplete_and_conflicting_grids():
    t, p, g = random_table().samples()
    keep = ~((t == 90.0) & (p == 45.0))  # a node off the poles
    with pytest.raises(ValueError, match="missing"):
        TablePattern.from_samples(t[keep], p[keep], g[keep])
    # a pole is one direction: a pole sample given at only some phi completes the row
    pole = ~((t == 0.0) & (p == 45.0))
    filled = TablePattern.from_samples(t[pole], p[pole], g[pole])
    assert filled.gain_dbi_grid[0, 3] == pytest.approx(np.mean(g[pole & (t == 0.0)]))
    with pytest.raises(ValueError, match="conflicting"):
        TablePattern.from_samples(np.append(t, t[5]), np.append(p, p[5]), np.append(g, g[5] + 1.0))
    # phi = 360 duplicates of phi = 0 are folded, not a new node
    sel = p == 0.0
    back = TablePattern.from_samples(np.append(t, t[sel]), np.append(p, p[sel] + 360.0), np.append(g, g[sel]))
    assert back.phi_deg.size == 24


def test_builtin_dut_pattern_peak_beamwidths_and_floor():
    cfg = RfConfig(dut_beam_tilt_deg=0.0)
    dut = DutPattern.from_config(cfg)
    assert float(dut.gain_dbi(0.0, 0.0)) == pytest.approx(cfg.dut_peak_gain_dbi)
    e_half, h_half = math.radians(cfg.dut_hpbw_e_deg / 2), math.radians(cfg.dut_hpbw_h_deg / 2)
    assert float(dut.gain_dbi(e_half, 0.0)) == pytest.approx(cfg.dut_peak_gain_dbi - 3.0, abs=1e-9)
    assert float(dut.gain_dbi(h_half, math.pi / 2)) == pytest.approx(cfg.dut_peak_gain_dbi - 3.0, abs=1e-9)
    assert float(dut.gain_dbi(math.pi, 0.0)) == pytest.approx(cfg.dut_peak_gain_dbi + cfg.dut_backlobe_db)


def test_builtin_dut_pattern_peaks_at_the_tilt():
    cfg = RfConfig()
    dut = DutPattern.from_config(cfg)
    theta = np.radians(np.arange(0.0, 60.0, 0.5))
    assert math.degrees(theta[np.argmax(dut.gain_dbi(theta, 0.0))]) == pytest.approx(cfg.dut_beam_tilt_deg)


def hpbw_deg(pattern, phi_rad: float) -> float:
    theta = np.radians(np.linspace(0.0, 20.0, 20001))
    g = pattern.gain_dbi(theta, phi_rad) - pattern.peak_gain_dbi
    return 2 * math.degrees(theta[np.argmax(g < -3.0)])


def test_builtin_horn_beamwidths_follow_aperture_theory():
    """Uniform aperture: HPBW = 50.8 lambda/b (E); cosine aperture: 68.8 lambda/a (H)."""
    horn = HornPattern(0.030, 0.040, 60.5e9)
    lam_m = 299_792_458.0 / 60.5e9
    assert hpbw_deg(horn, 0.0) == pytest.approx(50.8 * lam_m / 0.030, abs=HPBW_TOL_DEG)
    assert hpbw_deg(horn, math.pi / 2) == pytest.approx(68.8 * lam_m / 0.040, abs=HPBW_TOL_DEG)
    assert float(horn.gain_dbi(math.pi, 0.0)) == pytest.approx(horn.peak_gain_dbi + HORN_PATTERN_FLOOR_DB)


def test_sampled_builtin_equals_the_analytic_pattern_at_nodes():
    dut = DutPattern.from_config(RfConfig())
    table = sample_pattern(dut, 5.0, 10.0)
    assert table.gain_dbi_grid.shape == (37, 36)
    assert float(table.gain_dbi(math.radians(15.0), 0.0)) == pytest.approx(float(dut.gain_dbi(math.radians(15.0), 0.0)))
