"""As-built values: the calibrated profile file, the scenario fields it sets, the expected reading."""

from __future__ import annotations

import math

import numpy as np
import pytest
import tomli_w

from raptar_twin.errors import ScenarioError
from raptar_twin.rf.noise import dbm_to_mw, held_trace_mw, mw_to_dbm
from raptar_twin.rf.reading import ReadingModel
from raptar_twin.scenario.as_built import (
    AsBuilt,
    apply_profile_file,
    load_profile_file,
    profile_document,
    rig_fingerprint,
    scenario_as_built,
)
from raptar_twin.scenario.loader import load_scenario
from raptar_twin.scenario.spec import parse_scenario

from ..conftest import scenario_path

TRUTH = AsBuilt(-1.2, (1.0, -0.8, 0.6), (0.3, -0.5, 0.2), (0.7, -0.4, 0.0), 1.05)
GROUPS = ("chain_level", "bracket_translation", "bracket_rotation", "dut_offset",
          "dut_pattern_scale")


def _write(path, doc) -> None:
    path.write_bytes(tomli_w.dumps(doc).encode("utf-8"))


def _profile(tmp_path, scenario, groups=GROUPS, as_built=TRUTH):
    path = tmp_path / "profile.toml"
    _write(path, profile_document(as_built, groups, rig_fingerprint(scenario),
                                  uncertainty={"chain_level_db": 0.01}, calibrated_from=["r"],
                                  created_utc="2026-01-01T00:00:00+00:00"))
    return path


def test_profile_file_round_trips_into_the_scenario_fields(tmp_path):
    scenario = load_scenario("table4_8cm_20deg")
    calibrated = apply_profile_file(scenario, _profile(tmp_path, scenario))
    p = calibrated.placement
    assert p.bracket_error_m == pytest.approx((1e-3, -0.8e-3, 0.6e-3))
    assert p.bracket_error_deg == pytest.approx((0.3, -0.5, 0.2))
    assert p.dut_offset_m == pytest.approx((0.7e-3, -0.4e-3, 0.0))
    assert p.dut_position_tolerance_m == 0.0  # the fitted offset replaces the day's draw
    assert calibrated.rf.chain_level_error_db == pytest.approx(-1.2)
    assert calibrated.rf.dut_hpbw_e_deg == pytest.approx(scenario.rf.dut_hpbw_e_deg * 1.05)
    back = scenario_as_built(calibrated)
    assert back.bracket_translation_mm == pytest.approx(TRUTH.bracket_translation_mm)
    assert back.dut_offset_mm == pytest.approx(TRUTH.dut_offset_mm)
    assert rig_fingerprint(calibrated) == rig_fingerprint(scenario)  # same rig, as-built known


def test_only_the_written_groups_are_applied(tmp_path):
    scenario = load_scenario("table4_8cm_20deg")
    calibrated = apply_profile_file(scenario, _profile(tmp_path, scenario, ("chain_level",)))
    assert calibrated.rf.chain_level_error_db == pytest.approx(-1.2)
    assert calibrated.placement.bracket_error_m is None
    assert calibrated.placement.dut_offset_m == (0.0, 0.0, 0.0)


def test_a_profile_of_another_rig_is_refused(tmp_path):
    on_table = load_scenario("table4_8cm_20deg")
    on_riser = load_scenario("table4_5cm_10deg")
    assert rig_fingerprint(on_table) != rig_fingerprint(on_riser)
    assert rig_fingerprint(load_scenario("table4_15cm_15deg")) == rig_fingerprint(on_table)
    path = _profile(tmp_path, on_riser)
    with pytest.raises(ScenarioError) as err:
        apply_profile_file(on_table, path)
    assert err.value.field == "profile.rig_fingerprint"
    assert "different rig" in err.value.problem


@pytest.mark.parametrize("edit, field", [
    (lambda d: d["profile"].update(kind="impairments"), "profile.kind"),
    (lambda d: d["profile"].pop("rig_fingerprint"), "profile.rig_fingerprint"),
    (lambda d: d["as_built"].update(bracket_translation_mm=[1.0, 2.0]),
     "as_built.bracket_translation_mm"),
    (lambda d: d["as_built"].update(chain_level_db="low"), "as_built.chain_level_db"),
    (lambda d: d["as_built"].update(bracket_offset_mm=[0.0, 0.0, 0.0]),
     "as_built.bracket_offset_mm"),
    (lambda d: d["as_built"].update(dut_pattern_scale=0.0), "as_built.dut_pattern_scale"),
])
def test_bad_profile_files_name_the_field(tmp_path, edit, field):
    doc = profile_document(TRUTH, GROUPS, "abc", uncertainty={}, calibrated_from=[],
                           created_utc="x")
    edit(doc)
    path = tmp_path / "bad.toml"
    _write(path, doc)
    with pytest.raises(ScenarioError) as err:
        load_profile_file(path)
    assert err.value.field == field
    assert err.value.file == str(path)


def test_known_bracket_error_needs_both_halves():
    text = scenario_path("table4_8cm_20deg").read_text()
    with pytest.raises(ScenarioError) as err:
        parse_scenario(text + "\n[placement]\nbracket_error_m = [0.001, 0.0, 0.0]\n", "s.toml")
    assert err.value.field == "placement.bracket_error_deg"
    ok = parse_scenario(text + "\n[placement]\nbracket_error_m = [0.001, 0.0, 0.0]\n"
                        "bracket_error_deg = [0.0, 0.5, 0.0]\ndut_offset_m = [0.0, 0.001, 0.0]\n",
                        "s.toml")
    assert ok.placement.bracket_error_deg == (0.0, 0.5, 0.0)
    assert scenario_as_built(ok).dut_offset_mm == pytest.approx((0.0, 1.0, 0.0))


@pytest.mark.parametrize("snr_db, sweeps", [(40.0, 10000), (20.0, 1000), (8.0, 200), (30.0, 1)])
def test_expected_reading_matches_the_max_hold_it_models(snr_db, sweeps):
    """Mean and spread of the MAX-HOLD reading against draws of the same statistic the
    virtual PXA uses (rf.noise.held_trace_mw)."""
    noise_mw = float(dbm_to_mw(-78.0))
    tone_dbm = -78.0 + snr_db
    model = ReadingModel(noise_mw, sweeps, 0.0, 0.0)
    mean, sd = model.hold_stats_db(tone_dbm)
    rng = np.random.default_rng(7)
    draws = mw_to_dbm(held_trace_mw(np.full(40000, float(dbm_to_mw(tone_dbm))), noise_mw,
                                    sweeps, "MAXH", rng))
    assert mean[0] == pytest.approx(draws.mean(), abs=0.01)
    assert sd[0] == pytest.approx(draws.std(), rel=0.05, abs=0.002)
    if sweeps > 1:
        assert mean[0] > tone_dbm  # MAX HOLD reads high
    with_noise = ReadingModel(noise_mw, sweeps, 0.12, 0.1).sigma_db(tone_dbm)[0]
    assert with_noise == pytest.approx(math.sqrt(sd[0] ** 2 + 0.12 ** 2 + 0.1 ** 2))


def test_branch_spread_is_the_likelihood_weighted_spread_about_the_chosen_branch():
    from raptar_twin.studies.calibrate import _branch_spread

    chosen = np.array([0.0, -1.2])
    other = np.array([2.5, -1.0])
    # One branch alone: no spread.
    assert np.array_equal(_branch_spread([(40.0, chosen)], chosen, 1.0), np.zeros((2, 2)))
    # Two that fit alike: each half the weight, so the variance about the chosen one is d^2 / 2.
    tied = _branch_spread([(40.0, chosen), (40.0, other)], chosen, 1.0)
    d = other - chosen
    assert np.allclose(tied, np.outer(d, d) / 2)
    # A branch 4 chi-square worse weighs exp(-2) against 1; s^2 > 1 tempers the difference.
    w = np.exp(-2.0)
    assert np.allclose(_branch_spread([(40.0, chosen), (44.0, other)], chosen, 1.0),
                       np.outer(d, d) * w / (1 + w))
    w2 = np.exp(-1.0)
    assert np.allclose(_branch_spread([(40.0, chosen), (44.0, other)], chosen, 2.0),
                       np.outer(d, d) * w2 / (1 + w2))
