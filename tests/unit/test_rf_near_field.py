"""Near-field aperture coupling, installation scatterers and the chain level (rf/near_field.py,
rf/installation.py, the RfModel hooks): limits, convergence, what the reference may not see."""

from __future__ import annotations

import math

import numpy as np
import pytest

from raptar_twin.geometry import sphere_pose
from raptar_twin.rf import RfConfig, build_rf_model
from raptar_twin.rf.near_field import ApertureProbe
from raptar_twin.rf.patterns import HornPattern

FREQ_HZ = 60.5e9
APERTURE = (0.030, 0.040)  # E x H, the Quinstar WR-15 horn
OPTIMUM_FLARE_M = (0.0908, 0.1076)
FAR_M = 50.0  # far beyond 2 D^2 / lambda ~ 1 m
CONVERGED_DB = 0.05
FAR_FIELD_MATCH_DB = 0.1
EXACT_DB = 1e-9
DUT = np.eye(4)  # DUT antenna frame at the origin; the probe looks down at it


def _probe_at(r_m: float, theta_deg: float = 0.0, phi_deg: float = 0.0) -> np.ndarray:
    return sphere_pose(phi_deg, theta_deg, r_m)


def _effective_gain_db(probe: ApertureProbe, source_probe_frame) -> float:
    src = np.asarray(source_probe_frame, float)
    return 20.0 * math.log10(abs(probe.coupling(np.eye(4), src)) * np.linalg.norm(src))


def test_far_field_limit_is_the_aperture_theory_pattern():
    probe = ApertureProbe(*APERTURE, FREQ_HZ)
    horn = HornPattern(*APERTURE, FREQ_HZ)
    assert probe.peak_gain_dbi == pytest.approx(horn.peak_gain_dbi, abs=FAR_FIELD_MATCH_DB)
    assert _effective_gain_db(probe, [0, 0, FAR_M]) == pytest.approx(probe.peak_gain_dbi,
                                                                     abs=FAR_FIELD_MATCH_DB)
    for theta_deg, phi_deg in ((6.0, 0.0), (6.0, 90.0), (10.0, 45.0)):
        t, p = math.radians(theta_deg), math.radians(phi_deg)
        u = np.array([math.sin(t) * math.cos(p), math.sin(t) * math.sin(p), math.cos(t)])
        expected = float(horn.gain_dbi(t, p))
        assert _effective_gain_db(probe, FAR_M * u) == pytest.approx(expected, abs=0.2)


def test_flare_phase_error_lowers_the_gain_of_an_optimum_horn_by_about_2_db():
    ideal = ApertureProbe(*APERTURE, FREQ_HZ)
    optimum = ApertureProbe(*APERTURE, FREQ_HZ, *OPTIMUM_FLARE_M)
    loss_db = ideal.peak_gain_dbi - optimum.peak_gain_dbi
    assert 1.5 < loss_db < 2.5  # s = 1/4, t = 3/8: ~0.9 dB (E) + ~1.1 dB (H)


@pytest.mark.parametrize("source", [(0, 0, 0.04), (0.006, 0, 0.04), (0, 0.01, 0.05), (0.02, 0.02, 0.08)])
def test_default_node_rule_is_converged_in_the_scan_volume(source):
    coarse = ApertureProbe(*APERTURE, FREQ_HZ, *OPTIMUM_FLARE_M)
    dense = ApertureProbe(*APERTURE, FREQ_HZ, *OPTIMUM_FLARE_M, nodes_e=96, nodes_h=128)
    assert _effective_gain_db(coarse, source) == pytest.approx(_effective_gain_db(dense, source),
                                                               abs=CONVERGED_DB)


def test_near_field_coupling_is_far_below_friis_at_4_cm_and_recovers_with_range():
    probe = ApertureProbe(*APERTURE, FREQ_HZ, *OPTIMUM_FLARE_M)
    g = {r: _effective_gain_db(probe, [0, 0, r]) for r in (0.04, 0.08, 0.15, 1.0)}
    assert probe.peak_gain_dbi - g[0.04] > 10.0
    assert g[0.04] < g[0.08] < g[0.15] < g[1.0] < probe.peak_gain_dbi


def test_coupling_many_equals_coupling_one_by_one():
    probe = ApertureProbe(*APERTURE, FREQ_HZ, *OPTIMUM_FLARE_M, nodes_e=8, nodes_h=10)
    T = _probe_at(0.05, 20.0, 30.0)
    sources = np.random.default_rng(3).normal(0.0, 0.01, (4, 3))
    amps = np.array([1.0, 0.5j, -2.0, 0.1 + 0.1j])
    many = probe.coupling_many(T, sources, amps)
    one = [probe.coupling(T, s, a) for s, a in zip(sources, amps)]
    assert np.allclose(many, one, rtol=1e-12, atol=0)


def _nf_config(**kw) -> RfConfig:
    return RfConfig(near_field_enabled=True, horn_flare_e_m=OPTIMUM_FLARE_M[0],
                    horn_flare_h_m=OPTIMUM_FLARE_M[1], multipath_enabled=False, **kw)


def test_near_field_link_budget_terms_still_add_up_and_match_the_aperture_integral():
    model = build_rf_model(_nf_config())
    T = _probe_at(0.04, 15.0, 0.0)
    lb = model.link_budget(T, DUT)
    hand = (lb.tx_power_dbm + lb.dut_gain_dbi + lb.probe_gain_dbi + lb.free_space_db +
            lb.polarization_db - lb.mixer_conversion_loss_db - lb.cable_loss_db)
    assert lb.direct_power_dbm == pytest.approx(hand, abs=EXACT_DB)
    assert lb.total_power_dbm == lb.direct_power_dbm  # no multipath, no scatterers
    far = build_rf_model(RfConfig(multipath_enabled=False)).link_budget(T, DUT)
    assert lb.probe_gain_dbi < far.probe_gain_dbi - 8.0  # 4 cm: well below the far-field gain


def test_reference_never_sees_installation_scatterers_or_the_chain_error():
    T = _probe_at(0.04, 0.0, 0.0)
    plain = build_rf_model(_nf_config())
    installed = build_rf_model(_nf_config(installation_effects_enabled=True,
                                          probe_reflection_coefficient=0.3,
                                          dut_parasitic_coupling_db=-20.0,
                                          chain_level_error_db=-1.5))
    a, b = plain.link_budget(T, DUT), installed.link_budget(T, DUT)
    assert b.direct_power_dbm == pytest.approx(a.direct_power_dbm, abs=EXACT_DB)
    assert installed.free_space_power_dbm(T, DUT) == pytest.approx(plain.free_space_power_dbm(T, DUT),
                                                                  abs=EXACT_DB)
    assert {p.name for p in b.paths} >= {"direct", "board_edges", "parasitic_rx", "probe_board"}
    # The reference skips the multipath paths, not a digit of the direct one.
    for model, budget in ((plain, a), (installed, b)):
        for T_i in (T, _probe_at(0.08, 30.0, 40.0), _probe_at(0.15, 60.0, -120.0)):
            assert model.free_space_power_dbm(T_i, DUT) == \
                model.link_budget(T_i, DUT).direct_power_dbm
    assert b.chain_error_db == -1.5
    assert b.total_power_dbm == pytest.approx(b.direct_power_dbm + b.multipath_db - 1.5, abs=EXACT_DB)
    assert b.multipath_db != 0.0


def test_defaults_have_no_scatterers_and_keep_the_far_field_model():
    model = build_rf_model(RfConfig())
    assert model.aperture is None and model.secondary_sources == ()


def test_probe_board_standing_wave_has_period_half_a_wavelength_and_fades_off_broadside():
    cfg = _nf_config(installation_effects_enabled=True, edge_diffraction_coefficient=0.0,
                     probe_reflection_coefficient=0.3)
    model = build_rf_model(cfg)
    lam = cfg.wavelength_m
    r = 0.04 + np.linspace(0.0, 2.0 * lam, 81)
    ripple = np.array([model.link_budget(_probe_at(x), DUT).multipath_db for x in r])
    assert ripple.max() - ripple.min() > 1.0  # +-0.5 dB or more at 4 cm broadside
    spectrum = np.abs(np.fft.rfft(ripple - ripple.mean()))
    cycles = int(np.argmax(spectrum))  # dominant cycles over 2 lambda: period lambda / 2
    assert cycles == 4
    broadside = _path_db(model.link_budget(_probe_at(0.04), DUT), "probe_board")
    tilted = _path_db(model.link_budget(_probe_at(0.04, 30.0, 0.0), DUT), "probe_board")
    assert broadside > -15.0 and tilted < broadside - 20.0  # the return misses the aperture


def _path_db(lb, name: str) -> float:
    return next((p.amplitude_db for p in lb.paths if p.name == name), -math.inf)


def test_edge_diffraction_is_a_weak_correction_and_strongest_for_e_plane_edges():
    cfg = _nf_config(installation_effects_enabled=True)
    model = build_rf_model(cfg)
    # Toward the low-gain side at large theta the edge term grows (the direct field is weak there).
    low_gain_side = _path_db(model.link_budget(_probe_at(0.08, 60.0, 180.0), DUT), "board_edges")
    broadside = _path_db(model.link_budget(_probe_at(0.08), DUT), "board_edges")
    assert -35.0 < low_gain_side < -15.0
    assert broadside < low_gain_side - 10.0
    src = next(s for s in model.secondary_sources if s.name == "board_edges")
    hard = np.abs(src.normals_local[:, 0]) > 0.5  # edges across the E-field (x) diffract
    assert hard.sum() > 0 and (~hard).sum() > 0
