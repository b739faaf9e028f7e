"""Impairment profiles: one overlay for every scenario, valid fields, ideal off values, TOML round
trip, and the twin-side impairments they switch on (fixed bracket, day re-seating, manual placement)."""

from __future__ import annotations

import math
import tomllib

import numpy as np
import pytest

from raptar_twin.backends.clock import SimClock
from raptar_twin.backends.twin import (
    BRACKET_BUILD_SEED,
    TwinRobot,
    TwinWorld,
    draw_calibration_error,
)
from raptar_twin.errors import ScenarioError
from raptar_twin.geometry import invert, rotation_angle_rad
from raptar_twin.rf import RfConfig, rf_config_from_mapping
from raptar_twin.scenario.impairments import (
    MANUAL_PROBE_STATION,
    PROFILES,
    SEMI_ANECHOIC_LAB,
    apply_profile,
    dump_toml,
    get_profile,
)
from raptar_twin.scenario.loader import load_scenario
from raptar_twin.scenario.placement_spec import PlacementSpec
from raptar_twin.studies.fidelity import (
    PAPER,
    PAPER_REPEATABILITY_DB,
    ConfigResult,
    distance_to_range,
    evaluate_targets,
    manual_reduction_percent,
)

from ..conftest import TABLE_IV, scenario_path, shipped_scenarios

MM = 1e-3


def _profiled(name: str, profile, enabled=None):
    return apply_profile(load_scenario(scenario_path(name)), profile, enabled)


@pytest.mark.parametrize("profile", list(PROFILES.values()), ids=lambda p: p.name)
def test_profile_is_identical_for_every_table_iv_scenario(profile):
    applied = [_profiled(n, profile) for n in sorted(TABLE_IV)]
    rf = {tuple(sorted(s.rf_overrides)) for s in applied}
    rig = {(s.placement.bracket_tolerance_m, s.placement.bracket_tolerance_deg) for s in applied}
    robot = {s.robot.repeatability_m for s in applied}
    assert len(rf) == len(rig) == len(robot) == 1  # no per-scenario value anywhere
    # ... while each scenario keeps its own grid and rig geometry.
    assert len({s.grid for s in applied}) == len(TABLE_IV)
    assert {s.rig.riser for s in applied} == {True, False}


@pytest.mark.parametrize("profile", list(PROFILES.values()), ids=lambda p: p.name)
def test_every_setting_is_a_real_field_and_is_applied(profile):
    s = _profiled("table4_4cm_15deg", profile)
    rf = dict(s.rf_overrides)
    for setting in profile.settings:
        if setting.table == "rf":
            assert setting.key in rf
            expected = dict((x.key, x.value) for x in profile.settings if x.table == "rf")[setting.key]
            assert rf[setting.key] == expected
        else:
            assert hasattr(getattr(s, setting.table), setting.key), setting.key
        assert setting.why.strip()
    rf_config_from_mapping(rf)  # validates


def test_disabled_groups_take_their_ideal_values():
    s = _profiled("table4_8cm_20deg", SEMI_ANECHOIC_LAB, enabled=[])
    cfg = rf_config_from_mapping(dict(s.rf_overrides))
    assert cfg.near_field_enabled  # physics stays on
    assert not cfg.installation_effects_enabled and not cfg.multipath_enabled
    assert cfg.analyzer_jitter_sigma_db == cfg.dut_drift_sigma_db == cfg.chain_level_error_db == 0.0
    assert cfg.danl_dbm_per_hz <= -190.0
    assert s.placement.bracket_tolerance_m == s.placement.bracket_tolerance_deg == s.robot.repeatability_m == 0.0
    with pytest.raises(ValueError, match="unknown impairment 'bogus'"):
        SEMI_ANECHOIC_LAB.overlay(["bogus"])


def test_groups_are_named_and_the_manual_station_has_no_bracket_or_robot_error():
    assert "bracket" in SEMI_ANECHOIC_LAB.groups and "manual_placement" not in SEMI_ANECHOIC_LAB.groups
    assert "manual_placement" in MANUAL_PROBE_STATION.groups
    assert not {"bracket", "robot_repeatability"} & set(MANUAL_PROBE_STATION.groups)
    s = _profiled("table4_4cm_15deg", MANUAL_PROBE_STATION)
    assert s.placement.bracket_tolerance_m == 0.0 and s.robot.repeatability_m == 0.0
    assert s.placement.manual
    assert get_profile("semi_anechoic_lab") is SEMI_ANECHOIC_LAB
    with pytest.raises(ScenarioError, match="profile: unknown profile"):
        get_profile("anechoic")


@pytest.mark.parametrize("path", shipped_scenarios(), ids=lambda p: p.stem)
def test_toml_writer_round_trips_every_shipped_scenario(path):
    data = tomllib.loads(path.read_text())
    assert tomllib.loads(dump_toml(data)) == data


def test_applied_scenario_text_is_complete_and_reparses_to_the_same_scenario():
    from raptar_twin.scenario.spec import parse_scenario

    s = _profiled("table4_5cm_10deg", SEMI_ANECHOIC_LAB)
    again = parse_scenario(s.text, s.source)
    assert again == s and "[profile semi_anechoic_lab]" in s.description


# --- twin-side impairments ------------------------------------------------------------------------

def test_lab_bracket_is_fixed_for_the_rig_while_the_dut_is_reseated_every_day():
    s = _profiled("table4_8cm_20deg", SEMI_ANECHOIC_LAB)
    w1, w2 = TwinWorld(s, day_seed=1), TwinWorld(s, day_seed=2)
    fixed = draw_calibration_error(s.placement.bracket_tolerance_m, s.placement.bracket_tolerance_deg,
                                   BRACKET_BUILD_SEED)
    assert w1.calibration_error == w2.calibration_error == fixed
    d1, d2 = w1.day_installation, w2.day_installation
    assert d1 != d2
    imp = w1.placement
    for d in (d1, d2):
        assert all(abs(x) <= imp.dut_position_tolerance_m for x in d.dut_shift_m)
        assert all(abs(a) <= imp.dut_angle_tolerance_deg for a in d.dut_euler_deg)
        assert abs(d.probe_roll_deg) <= imp.probe_roll_tolerance_deg
    # The as-built DUT frame is shifted and tilted by exactly the day's draw.
    shift = w1.T_world_dut[:3, 3] - np.asarray(s.rig.sphere_centre_m)
    assert np.allclose(shift, d1.dut_shift_m, atol=1e-12)
    assert math.degrees(rotation_angle_rad(w1.T_world_dut[:3, :3])) <= math.sqrt(3) * imp.dut_angle_tolerance_deg
    # The horn roll turns the aperture about its own boresight only.
    err = invert(w1.T_offset_nominal) @ w1.T_offset
    legacy = TwinWorld(s, calibration_error=w1.calibration_error, placement=PlacementSpec())
    roll_only = invert(legacy.T_offset) @ w1.T_offset
    assert np.allclose(roll_only[:3, 3], 0.0, atol=1e-12)
    assert np.allclose(roll_only[:3, 2], [0, 0, 1], atol=1e-12)
    assert math.degrees(rotation_angle_rad(roll_only[:3, :3])) == pytest.approx(abs(d1.probe_roll_deg), abs=1e-9)
    assert not np.allclose(err, np.eye(4))


def test_legacy_scenario_keeps_the_daily_bracket_draw_and_an_ideal_dut():
    s = load_scenario(scenario_path("table4_8cm_20deg"))
    w = TwinWorld(s, day_seed=3)
    assert w.calibration_error == draw_calibration_error(s.placement.bracket_tolerance_m,
                                                         s.placement.bracket_tolerance_deg, 3)
    assert np.allclose(w.T_world_dut, w.scene.dut_pose()) and w.day_installation.probe_roll_deg == 0.0


MANUAL_SAMPLES = 400
SIGMA_REL_TOL = 0.2  # sample sigma of 400 draws is within ~7 % (1 sigma) of the true one


def test_manual_station_displaces_the_true_probe_per_point_by_its_sigmas():
    s = _profiled("table4_8cm_20deg", MANUAL_PROBE_STATION)
    imp = s.placement
    robot = TwinRobot(TwinWorld(s, day_seed=0), SimClock(), np.random.default_rng(5))
    physics_pose = robot.scene.site_pose(robot.data, robot.scene.probe_site)
    shifts, tilts = [], []
    for _ in range(MANUAL_SAMPLES):
        robot._placement = robot._draw_placement()
        T = robot.true_poses()[0]
        err = invert(physics_pose) @ T
        shifts.append(err[:3, 3])
        tilts.append(math.degrees(math.acos(np.clip(err[2, 2], -1, 1))))
    shifts = np.array(shifts)
    assert np.std(shifts, axis=0) == pytest.approx(np.full(3, imp.manual_position_sigma_m), rel=SIGMA_REL_TOL)
    # Boresight tilt from two independent axes of sigma s: Rayleigh, mean s * sqrt(pi / 2).
    assert np.mean(tilts) == pytest.approx(imp.manual_pointing_sigma_deg * math.sqrt(math.pi / 2),
                                           rel=SIGMA_REL_TOL)
    lab = TwinRobot(TwinWorld(_profiled("table4_8cm_20deg", SEMI_ANECHOIC_LAB)), SimClock(),
                    np.random.default_rng(5))
    assert np.array_equal(lab._draw_placement(), np.eye(4))  # the robot places exactly


# --- target bookkeeping (pure) ---------------------------------------------------------------------

def _config(name: str, mae: float, rho: float, rep: float, d2d: float) -> ConfigResult:
    return ConfigResult(name, "p", 1, {"mae_db": mae, "pearson": rho}, {}, rep, d2d, None)


def test_targets_use_the_stated_tolerances():
    assert distance_to_range(0.17, *PAPER_REPEATABILITY_DB) == 0.0
    assert distance_to_range(0.30, *PAPER_REPEATABILITY_DB) == pytest.approx(0.11)
    assert manual_reduction_percent(1.41, 2.22) == pytest.approx(36.5, abs=0.05)
    auto = {n: _config(n, PAPER[n].mae_db + 0.29, 0.981, 0.2, 0.3) for n in PAPER}
    auto["table4_8cm_20deg"] = _config("table4_8cm_20deg", PAPER["table4_8cm_20deg"].mae_db - 0.31,
                                       0.979, 0.30, 0.35)
    manual = {"table4_4cm_15deg": _config("table4_4cm_15deg", 2.7, 0.99, 0.2, 0.2)}
    targets = evaluate_targets(auto, manual)
    missed = {(t.name.split()[0], t.config) for t in targets if not t.ok}
    assert missed == {("MAE", "table4_8cm_20deg"), ("rho", "table4_8cm_20deg"),
                      ("repeatability", "table4_8cm_20deg"), ("day-to-day", "table4_8cm_20deg")}
    red = next(t for t in targets if t.name.startswith("manual"))
    assert red.ok and red.twin == pytest.approx(100 * (2.7 - 1.70) / 2.7)
    assert all(t.reason for t in targets if not t.ok) and not any(t.reason for t in targets if t.ok)


def test_default_rf_config_is_unchanged_by_the_new_fields():
    cfg = RfConfig()
    assert not cfg.near_field_enabled and not cfg.installation_effects_enabled
    assert cfg.chain_level_error_db == 0.0 and PlacementSpec().bracket_error_per_day


def test_faulted_campaigns_are_reported_and_left_out_of_the_statistics():
    from raptar_twin.studies.sweep import budget_rows

    def res(c, label, i, mae, error=None):
        return {"key": [c, label, i], "mae_db": mae, "rmse_db": mae, "pearson": 0.99, "error": error,
                "seed": i, "day": i}

    rows = budget_rows([res(0, "none", 0, 0.0), res(0, "none", 1, 0.0),
                        res(1, "bracket", 1, None, "RobotFault: contact"), res(1, "bracket", 0, 0.5)])
    bracket = rows[1]
    assert (bracket.impairment, bracket.samples, bracket.failed) == ("bracket", 1, 1)
    assert bracket.mae_db_mean == 0.5 and bracket.delta_mae_db == 0.5
    assert rows[0].failed == 0 and rows[0].samples == 2
