"""RfModel against hand-computed link budgets: Friis slope, polarization, multipath, noise."""

from __future__ import annotations

import math

import numpy as np
import pytest

from raptar_twin.geometry import make_transform, probe_pose, rot_x, rot_z
from raptar_twin.rf import (
    DutPattern,
    HornPattern,
    PlaneReflector,
    RfConfig,
    RfModel,
    TablePattern,
    build_rf_model,
    rig_reflectors,
)
from raptar_twin.rf.config import SPEED_OF_LIGHT_M_PER_S

FRIIS_TOL_DB = 0.01
EXACT_TOL_DB = 1e-9
DUT_POS_M = np.array([0.44, 0.17, 0.1225])


def dut_pose(yaw_rad: float = 0.0) -> np.ndarray:
    return make_transform(rot_z(yaw_rad), DUT_POS_M)


def boresight_probe(radius_m: float, roll_rad: float = 0.0) -> np.ndarray:
    """Probe straight above the DUT looking down (+z_probe = -z_world), E-field rolled about z."""
    return make_transform(rot_x(math.pi) @ rot_z(roll_rad), DUT_POS_M + [0.0, 0.0, radius_m])


def isotropic(name: str = "iso") -> TablePattern:
    return TablePattern(np.array([0.0, 180.0]), np.array([0.0]), np.zeros((2, 1)), name)


def free_space_model(**overrides) -> RfModel:
    cfg = RfConfig(multipath_enabled=False, noise_enabled=False, **overrides)
    return build_rf_model(cfg)


def test_friis_slope_is_minus_20_db_per_decade_at_boresight():
    model = free_space_model()
    Td = dut_pose()
    for r in (0.02, 0.03, 0.05):
        p_near = model.received_power_dbm(boresight_probe(r), Td)
        p_far = model.received_power_dbm(boresight_probe(10 * r), Td)
        assert p_near - p_far == pytest.approx(20.0, abs=FRIIS_TOL_DB)
    # and the regression slope over a decade of radii
    radii = np.geomspace(0.03, 0.3, 9)
    p = [model.received_power_dbm(boresight_probe(r), Td) for r in radii]
    slope = np.polyfit(np.log10(radii), p, 1)[0]
    assert slope == pytest.approx(-20.0, abs=FRIIS_TOL_DB)


def test_link_budget_matches_hand_computation_at_boresight():
    cfg = RfConfig(multipath_enabled=False, noise_enabled=False, dut_beam_tilt_deg=0.0,
                   tx_power_dbm=4.0, dut_peak_gain_dbi=6.0, mixer_conversion_loss_db=20.0, cable_loss_db=1.5)
    model = build_rf_model(cfg)
    r = 0.05
    lb = model.link_budget(boresight_probe(r), dut_pose())
    lam = SPEED_OF_LIGHT_M_PER_S / 60.5e9
    horn_dbi = HornPattern(0.030, 0.040, 60.5e9).peak_gain_dbi
    hand = 4.0 + 6.0 + horn_dbi + 20 * math.log10(lam / (4 * math.pi * r)) - 20.0 - 1.5
    assert lb.distance_m == pytest.approx(r, abs=1e-12)
    assert lb.dut_theta_deg == pytest.approx(0.0, abs=1e-9)
    assert lb.probe_theta_deg == pytest.approx(0.0, abs=1e-9)
    assert lb.polarization_db == pytest.approx(0.0, abs=EXACT_TOL_DB)
    assert lb.total_power_dbm == pytest.approx(hand, abs=EXACT_TOL_DB)
    assert lb.free_space_db == pytest.approx(-42.06, abs=0.01)  # 20 log10(4.955 mm / (4 pi 5 cm))


def test_horn_peak_gain_matches_aperture_formula():
    """Uniform x cosine aperture: D = 4 pi A (8/pi^2) / lambda^2 (obliquity adds < 0.1 dB)."""
    lam = SPEED_OF_LIGHT_M_PER_S / 60.5e9
    hand_dbi = 10 * math.log10(4 * math.pi * 0.030 * 0.040 * (8 / math.pi**2) / lam**2)
    assert HornPattern(0.030, 0.040, 60.5e9).peak_gain_dbi == pytest.approx(hand_dbi, abs=0.15)


def test_polarization_copolar_is_0_db_and_crossed_is_the_floor():
    model = free_space_model()
    Td = dut_pose()
    co = model.link_budget(boresight_probe(0.05), Td)
    crossed = model.link_budget(boresight_probe(0.05, roll_rad=math.pi / 2), Td)
    flipped = model.link_budget(boresight_probe(0.05, roll_rad=math.pi), Td)
    half = model.link_budget(boresight_probe(0.05, roll_rad=math.pi / 4), Td)
    assert co.polarization_db == pytest.approx(0.0, abs=EXACT_TOL_DB)
    assert flipped.polarization_db == pytest.approx(0.0, abs=EXACT_TOL_DB)  # a 180 deg roll is harmless
    assert crossed.polarization_db < -30.0
    assert crossed.polarization_db == pytest.approx(model.config.cross_pol_floor_db, abs=1e-6)
    floor = 10 ** (model.config.cross_pol_floor_db / 10)
    assert half.polarization_db == pytest.approx(10 * math.log10(0.5 + 0.5 * floor), abs=1e-9)
    # the polarization term is the only difference between co and crossed
    assert co.total_power_dbm - crossed.total_power_dbm == pytest.approx(-model.config.cross_pol_floor_db, abs=1e-6)


def test_configured_cross_pol_floor_is_used():
    model = free_space_model(cross_pol_floor_db=-42.0)
    crossed = model.link_budget(boresight_probe(0.05, roll_rad=math.pi / 2), dut_pose())
    assert crossed.polarization_db == pytest.approx(-42.0, abs=1e-6)


def test_theta_polarized_scan_at_the_pole_depends_on_phi():
    """Probe E along e_theta: at theta = 0 the co-pol factor is cos^2(phi) vs the DUT x axis."""
    model = free_space_model()
    Td = dut_pose()
    for phi in (0.0, 30.0, 60.0, 90.0):
        lb = model.link_budget(probe_pose(Td, phi, 0.0, 0.05), Td)
        c2 = math.cos(math.radians(phi)) ** 2
        floor = 10 ** (model.config.cross_pol_floor_db / 10)
        assert lb.polarization_db == pytest.approx(10 * math.log10(c2 + floor * (1 - c2)), abs=1e-6)


def test_polarization_uses_3d_vectors_off_axis():
    """Off broadside in the E-plane the theta-polarized probe stays co-polar; DUT yaw rotates it."""
    model = free_space_model()
    lb = model.link_budget(probe_pose(dut_pose(), 0.0, 40.0, 0.05), dut_pose())
    assert lb.polarization_db == pytest.approx(0.0, abs=1e-9)
    yawed = dut_pose(math.pi / 2)  # DUT E-field now along world y; the probe stays in the x-z plane
    lb_y = model.link_budget(probe_pose(dut_pose(), 0.0, 40.0, 0.05), yawed)
    assert lb_y.polarization_db == pytest.approx(model.config.cross_pol_floor_db, abs=1e-6)


def test_link_budget_terms_add_up_off_axis():
    model = build_rf_model(RfConfig(noise_enabled=False))
    Td = dut_pose()
    lb = model.link_budget(probe_pose(Td, 37.0, 23.0, 0.08), Td)
    terms = (lb.tx_power_dbm + lb.dut_gain_dbi + lb.probe_gain_dbi + lb.free_space_db + lb.polarization_db
             - lb.mixer_conversion_loss_db - lb.cable_loss_db)
    assert lb.direct_power_dbm == pytest.approx(terms, abs=EXACT_TOL_DB)
    assert lb.total_power_dbm == pytest.approx(lb.direct_power_dbm + lb.multipath_db, abs=EXACT_TOL_DB)
    assert lb.dut_theta_deg == pytest.approx(23.0, abs=1e-6)
    assert lb.dut_phi_deg == pytest.approx(37.0, abs=1e-6)
    assert lb.probe_theta_deg == pytest.approx(0.0, abs=1e-6)  # look-at pose: boresight on the DUT


def test_two_ray_interference_matches_hand_formula():
    """Isotropic antennas over one plane: P/P_direct = |1 + Gamma (r/L) exp(-j k (L - r))|^2."""
    cfg = RfConfig(noise_enabled=False, cross_pol_floor_db=-300.0)
    h, r, gamma = 0.1025, 0.05, -0.7
    plane = PlaneReflector("floor", np.array([0.0, 0.0, DUT_POS_M[2] - h]), np.array([0.0, 0.0, 1.0]), gamma)
    model = RfModel(cfg, isotropic("dut"), isotropic("probe"), [plane])
    lb = model.link_budget(boresight_probe(r), dut_pose())
    L = r + 2 * h
    k = 2 * math.pi / cfg.wavelength_m
    hand_db = 20 * math.log10(abs(1 + gamma * (r / L) * np.exp(-1j * k * (L - r))))
    assert lb.multipath_db == pytest.approx(hand_db, abs=1e-9)
    assert [p.name for p in lb.paths] == ["direct", "floor"]
    assert lb.paths[1].length_m == pytest.approx(L, abs=1e-12)


def test_multipath_off_and_planes_behind_give_the_direct_path():
    Td, Tp = dut_pose(), probe_pose(dut_pose(), 20.0, 30.0, 0.08)
    on = build_rf_model(RfConfig(noise_enabled=False)).link_budget(Tp, Td)
    off = build_rf_model(RfConfig(noise_enabled=False, multipath_enabled=False)).link_budget(Tp, Td)
    assert off.total_power_dbm == off.direct_power_dbm == pytest.approx(on.direct_power_dbm, abs=EXACT_TOL_DB)
    assert on.multipath_db != 0.0
    assert {p.name for p in on.paths} == {"direct", "table", "table_absorber", "overhead_absorber"}
    # a plane the DUT is behind contributes nothing
    behind = PlaneReflector("wall", DUT_POS_M + [0, 0, 1.0], np.array([0.0, 0.0, 1.0]), -1.0)
    model = RfModel(RfConfig(noise_enabled=False), DutPattern.from_config(RfConfig()),
                    HornPattern.from_config(RfConfig()), [behind])
    assert model.link_budget(Tp, Td).multipath_db == 0.0


def test_rig_reflectors_follow_the_table_and_config():
    cfg = RfConfig(overhead_absorber_height_m=0.4, table_absorber_thickness_m=0.005)
    table, sheet, overhead = rig_reflectors(cfg, table_top_z_m=0.02)
    assert table.point_m[2] == pytest.approx(0.02) and table.normal[2] == 1.0
    assert sheet.point_m[2] == pytest.approx(0.025)
    assert overhead.point_m[2] == pytest.approx(0.42) and overhead.normal[2] == -1.0
    assert table.reflection_coefficient == cfg.table_reflection_coefficient


def test_received_power_noise_is_seeded_and_unbiased():
    model = build_rf_model(RfConfig())
    Tp, Td = boresight_probe(0.05), dut_pose()
    clean = model.received_power_dbm(Tp, Td, None)
    a = [model.received_power_dbm(Tp, Td, np.random.default_rng(7)) for _ in range(2)]
    assert a[0] == a[1]  # same seed, same draw
    draws = np.array([model.received_power_dbm(Tp, Td, np.random.default_rng(s)) for s in range(400)])
    assert np.std(draws) > 0.01  # noise is really on
    assert np.mean(draws) == pytest.approx(clean, abs=0.02)
    # noise_enabled = False silences the rng
    quiet = build_rf_model(RfConfig(noise_enabled=False))
    assert quiet.received_power_dbm(Tp, Td, np.random.default_rng(1)) == quiet.received_power_dbm(Tp, Td)


def test_bad_poses_are_rejected():
    model = free_space_model()
    with pytest.raises(ValueError, match="4x4"):
        model.received_power_dbm(np.eye(3), dut_pose())
    with pytest.raises(ValueError, match="coincide"):
        model.received_power_dbm(dut_pose(), dut_pose())


def test_default_levels_are_in_the_published_ballpark():
    """Peak over the Table IV theta rings within 6 dB of the published max P_rx (far-field model)."""
    model = build_rf_model(RfConfig(noise_enabled=False))
    Td = dut_pose()
    published = {0.04: -26.3, 0.05: -27.8, 0.08: -29.0, 0.15: -30.0}
    for r, p_pub in published.items():
        peak = max(model.received_power_dbm(probe_pose(Td, phi, th, r), Td)
                   for th in range(0, 61, 5) for phi in range(0, 360, 30))
        assert abs(peak - p_pub) < 6.0, (r, peak)
