"""``raptar-twin check`` through the real CLI: bands that hold, a violated band (exit 4, one
table row, JUnit), bad input and faults, baselines, and suggested bands that hold for new seeds."""

from __future__ import annotations

import re
import xml.etree.ElementTree as ET

import pytest

from raptar_twin.scenario.expect_spec import BAND_METRICS
from raptar_twin.scenario.loader import load_scenario

from ..cli_helpers import run_cli
from ..conftest import scenario_path

pytestmark = pytest.mark.slow  # whole campaigns

SCENARIO = "table4_8cm_20deg"
EXIT_BANDS = 4


def _variant(tmp_path, name: str, old: str, new: str):
    text = scenario_path(SCENARIO).read_text()
    assert old in text
    path = tmp_path / f"{name}.toml"
    path.write_text(text.replace(old, new))
    return path


def _rows(stdout: str) -> dict[str, list[str]]:
    rows = {}
    for line in stdout.splitlines()[1:]:
        cells = re.split(r"\s{2,}", line.strip())
        rows[cells[1]] = cells
    return rows


def test_bands_that_hold_exit_0_and_the_junit_report_is_all_green(tmp_path):
    result = run_cli("check", SCENARIO, "--out", tmp_path / "runs", "--junit",
                     tmp_path / "report.xml")
    assert result.returncode == 0, result.stdout + result.stderr
    rows = _rows(result.stdout)
    assert {"coverage", "mae_db", "rmse_db", "pearson", "max_prx_dbm", "peak_theta_deg",
            "repeat_mae_db"} <= set(rows)
    assert all(cells[-1] == "ok" for cells in rows.values())
    suite = ET.parse(tmp_path / "report.xml").getroot().find("testsuite")
    assert suite.get("failures") == "0" and int(suite.get("tests")) == len(rows)


def test_an_mae_band_below_the_twin_exits_4_naming_metric_value_and_band(tmp_path):
    band = load_scenario(SCENARIO).expect.band("mae_db")
    tight = _variant(tmp_path, "tight", f"mae_db = [{band[0]}, {band[1]}]", "mae_db = [0.1, 0.5]")
    result = run_cli("check", tight, "--out", tmp_path / "runs", "--junit",
                     tmp_path / "report.xml")
    assert result.returncode == EXIT_BANDS, result.stdout + result.stderr
    rows = _rows(result.stdout)
    mae = rows["mae_db"]
    assert mae[0] == SCENARIO and mae[-1] == "FAIL" and mae[3] == "[0.1, 0.5]"
    assert float(mae[2]) > 0.5
    assert [m for m, cells in rows.items() if cells[-1] == "FAIL"] == ["mae_db"]
    cases = ET.parse(tmp_path / "report.xml").getroot().iter("testcase")
    failed = [(c.get("classname"), c.get("name")) for c in cases if c.find("failure") is not None]
    assert failed == [(SCENARIO, "mae_db")]


def test_bad_input_exits_2_and_a_backend_fault_3(tmp_path):
    missing = run_cli("check", "no_such_scenario", "--out", tmp_path / "a")
    assert missing.returncode == 2 and missing.stderr.count("\n") == 1
    hung = _variant(tmp_path, "hung", "[rig]", "[acquisition]\ntimeout_s = 0.0001\n\n[rig]")
    fault = run_cli("check", hung, "--out", tmp_path / "b")
    assert fault.returncode == 3, fault.stdout + fault.stderr
    assert "InstrumentError" in fault.stderr and "Traceback" not in fault.stderr


def test_baselines_pass_against_themselves_and_name_a_bracket_drift(tmp_path):
    base = tmp_path / "baseline"
    accepted = run_cli("check", SCENARIO, "--out", tmp_path / "r0", "--baseline", base,
                       "--accept")
    assert accepted.returncode == 0, accepted.stdout + accepted.stderr
    same = run_cli("check", SCENARIO, "--out", tmp_path / "r1", "--baseline", base)
    assert same.returncode == 0, same.stdout
    assert _rows(same.stdout)["baseline.power_diff_db_max"][2] == "0"
    # Another as-built day: the bracket sits ~1.6 mm / 0.4 deg elsewhere.
    drifted = run_cli("check", SCENARIO, "--out", tmp_path / "r2", "--baseline", base,
                      "--day", "3")
    assert drifted.returncode == EXIT_BANDS, drifted.stdout
    failing = {m for m, cells in _rows(drifted.stdout).items() if cells[-1] == "FAIL"}
    assert "baseline.power_diff_db_max" in failing
    # A baseline of another version of the scenario is refused before anything runs.
    other = _variant(tmp_path, "other", "theta_deg = [0, 20, 40, 60]", "theta_deg = [0, 20, 40]")
    refused = run_cli("check", other, "--out", tmp_path / "r3", "--baseline", base)
    assert refused.returncode == 2 and refused.stderr.count("\n") == 1
    assert "scenario_hash" in refused.stderr and not (tmp_path / "r3").exists()


@pytest.mark.extended  # three more seeds of every shipped scenario: a study of minutes
def test_suggested_bands_hold_for_three_new_seeds(tmp_path):
    suggested = run_cli("check", SCENARIO, "--suggest", "--seeds", "3", "--out", tmp_path / "s",
                        "--workers", "2")
    assert suggested.returncode == 0, suggested.stderr
    lines = [line for line in suggested.stdout.splitlines() if " = [" in line]
    assert {line.split(" = ")[0] for line in lines} == set(BAND_METRICS)
    text = scenario_path(SCENARIO).read_text()
    text = re.sub(rf"^({'|'.join(BAND_METRICS)}) = .*\n", "", text, flags=re.M)
    pasted = tmp_path / "pasted.toml"
    pasted.write_text(text.rstrip("\n") + "\n" + "\n".join(lines) + "\n")
    for seed in (11, 12, 13):
        result = run_cli("check", pasted, "--seed", str(seed), "--out", tmp_path / f"c{seed}")
        assert result.returncode == 0, result.stdout
