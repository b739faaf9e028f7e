"""Scenario validation: good files load into frozen dataclasses; bad ones fail in one line."""

from __future__ import annotations

import dataclasses

import pytest

from raptar_twin.errors import ScenarioError
from raptar_twin.scenario.expect_spec import BAND_METRICS
from raptar_twin.scenario.loader import load_scenario
from raptar_twin.scenario.spec import parse_scenario

from ..cli_helpers import run_cli
from ..conftest import shipped_scenarios

GOOD = """
name = "ok"
[grid]
[[grid.shells]]
radius_m = 0.05
dphi_deg = 10
theta_deg = [10, 20]
[rig]
riser = true
[planning]
planner = "RRTConnect"
"""


@pytest.mark.parametrize("path", shipped_scenarios(), ids=lambda p: p.stem)
def test_shipped_scenarios_validate(path):
    result = run_cli("validate", path)
    assert result.returncode == 0, result.stderr
    assert "ok" in result.stdout


def test_scenario_is_frozen_and_complete():
    s = parse_scenario(GOOD, "good.toml")
    assert s.rig.riser and s.rig.sphere_centre_m[2] == pytest.approx(0.225)
    with pytest.raises(dataclasses.FrozenInstanceError):
        s.name = "x"  # type: ignore[misc]
    with pytest.raises(dataclasses.FrozenInstanceError):
        s.grid.shells[0].radius_m = 1.0  # type: ignore[misc]


BAD_CASES = {
    "missing_field": (GOOD.replace("radius_m = 0.05\n", ""), "grid.shells[0].radius_m",
                      "missing"),
    "negative_radius": (GOOD.replace("radius_m = 0.05", "radius_m = -0.04"),
                        "grid.shells[0].radius_m", "> 0"),
    "theta_above_90": (GOOD.replace("theta_deg = [10, 20]", "theta_max_deg = 95\ndtheta_deg = 5"),
                       "grid.shells[0].theta_max_deg", "<= 90"),
    "unknown_planner": (GOOD.replace('"RRTConnect"', '"RRTFast"'), "planning.planner",
                        "RRTConnect"),
    "wrong_type": (GOOD.replace("riser = true", 'riser = "yes"'), "rig.riser", "true or false"),
    "unknown_key": (GOOD.replace("riser = true", "risr = true"), "rig.risr",
                    "unknown field (did you mean 'riser'?)"),
    "misspelt_required_key": (GOOD.replace("radius_m = 0.05", "radius_n = 0.05"),
                              "grid.shells[0].radius_m", "missing required field; the table has "
                              "'radius_n', unknown here: a misspelling of 'radius_m'?"),
    "bad_toml": ("name = [", None, "not a valid TOML scenario file"),
    "dphi_not_dividing": (GOOD.replace("dphi_deg = 10", "dphi_deg = 7"),
                          "grid.shells[0].dphi_deg", "divide 360"),
    "unknown_power_from": (GOOD + '[acquisition]\npower_from = "peak"\n', "acquisition.power_from",
                           "unknown value 'peak'; valid choices: marker, trace"),
    "zero_dynamic_range": (GOOD + "[analysis]\ndynamic_range_db = 0\n",
                           "analysis.dynamic_range_db", "> 0"),
}


@pytest.mark.parametrize("case", sorted(BAD_CASES))
def test_bad_scenario_exits_2_with_one_line_naming_the_field(case, tmp_path):
    text, field, problem = BAD_CASES[case]
    path = tmp_path / f"{case}.toml"
    path.write_text(text)
    result = run_cli("validate", path)
    assert result.returncode == 2
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1, result.stderr
    # A problem of the whole file names no field (and no placeholder for one).
    assert lines[0].startswith(f"error: {path}: {problem if field is None else field + ': '}")
    assert problem in lines[0] and not any(p in lines[0] for p in (": -:", "<toml>", "<file>"))
    assert "Traceback" not in result.stderr and result.stdout == ""


def test_the_dynamic_range_mask_defaults_to_20_db_and_is_the_scenarios_to_choose():
    assert parse_scenario(GOOD).analysis.dynamic_range_db == 20.0
    chosen = parse_scenario(GOOD + "[analysis]\ndynamic_range_db = 35.5\n")
    assert chosen.analysis.dynamic_range_db == 35.5
    assert chosen.analysis.convergence_threshold_db == 0.5


def test_power_from_defaults_to_the_trace_and_reaches_the_analyzer_settings():
    from raptar_twin.campaign.controller import analyzer_settings

    assert parse_scenario(GOOD).acquisition.power_from == "trace"
    marker = parse_scenario(GOOD + '[acquisition]\npower_from = "marker"\n')
    assert analyzer_settings(marker).power_from == "marker"


def test_missing_file_is_bad_input(tmp_path):
    result = run_cli("validate", tmp_path / "nope.toml")
    assert result.returncode == 2 and "nope.toml: no such scenario file" in result.stderr


def test_error_object_carries_file_field_problem():
    with pytest.raises(ScenarioError) as info:
        parse_scenario(BAD_CASES["negative_radius"][0], "x.toml")
    assert (info.value.file, info.value.field) == ("x.toml", "grid.shells[0].radius_m")


def test_load_scenario_reads_file(tmp_path):
    path = tmp_path / "s.toml"
    path.write_text(GOOD)
    assert load_scenario(path).source == str(path)


def test_safety_clearance_may_not_exceed_the_planning_clearance(tmp_path):
    path = tmp_path / "s.toml"
    path.write_text(GOOD + "[robot]\nsafety_clearance_m = 0.005\n[ik]\nmin_clearance_m = 0.002\n")
    result = run_cli("validate", path)
    assert result.returncode == 2
    assert f"{path}: robot.safety_clearance_m: must not exceed" in result.stderr


@pytest.mark.parametrize("path", shipped_scenarios(), ids=lambda p: p.stem)
def test_every_shipped_scenario_declares_regression_bands(path):
    scenario = load_scenario(path)
    expect = scenario.expect
    assert expect.coverage_min is not None
    # The self-test checks its peak, a fault rehearsal its recovery, not an MAE.
    if not path.stem.startswith("selftest") and not scenario.faults.any:
        assert expect.repeat_mae_db_max is not None
        assert {m for m, _, _ in expect.bands} == set(BAND_METRICS)
        for metric, low, high in expect.bands:
            assert low <= high, metric


def test_bands_are_two_sided_and_checked_on_both_sides(tmp_path):
    path = tmp_path / "bands.toml"
    path.write_text(GOOD + "[expect]\ncoverage_min = 0.9\nmae_db = [1.0, 1.4]\npearson = [0.98, 0.99]\n")
    expect = load_scenario(path).expect
    assert expect.band("mae_db") == (1.0, 1.4) and expect.band("rmse_db") is None
    ok = {"coverage": 1.0, "mae_db": 1.2, "pearson": 0.985}
    assert expect.violations(ok) == []
    assert expect.violations(dict(ok, mae_db=0.9)) == ["mae_db 0.9 outside [1, 1.4]"]
    assert expect.violations(dict(ok, mae_db=1.5)) == ["mae_db 1.5 outside [1, 1.4]"]
    assert expect.violations(dict(ok, pearson=None)) == ["pearson None outside [0.98, 0.99]"]
    assert expect.violations(dict(ok, coverage=0.5)) == ["coverage 0.5 outside >= 0.9"]


@pytest.mark.parametrize("line,problem", [("mae_db = [1.4, 1.0]", "expect.mae_db: band"),
                                          ("mae_db = [1.0]", "expect.mae_db"),
                                          ("mae_db_max = 1.5", "expect.mae_db_max: unknown field")])
def test_bad_bands_are_one_line_errors(tmp_path, line, problem):
    path = tmp_path / "bad.toml"
    path.write_text(GOOD + f"[expect]\n{line}\n")
    result = run_cli("validate", path)
    assert result.returncode == 2 and "Traceback" not in result.stderr
    assert f"{path}: {problem}" in result.stderr and result.stderr.count("\n") == 1
