"""Commands a user runs, through the real CLI: ``plan --json`` keys and numbers,
``report --reference`` against an independent MAE, ``reproduce`` on thinned grids."""

from __future__ import annotations

import csv
import json
import tomllib
from pathlib import Path

import numpy as np
import pytest
import tomli_w

from raptar_twin.campaign.journal import JOURNAL_NAME, read_journal
from raptar_twin.scenario.as_built import AsBuilt, profile_document, rig_fingerprint
from raptar_twin.scenario.impairments import dump_toml
from raptar_twin.scenario.loader import load_scenario

from ..cli_helpers import run_cli
from ..conftest import SCENARIO_DIR, TABLE_IV

SCENARIO = "table4_8cm_20deg"
PLAN_KEYS = {"scenario", "points", "reachable", "coverage", "ik_median_ms", "planning_median_ms",
             "planning_p95_ms", "path_length_rad_mean", "home_fallbacks", "estimated_lab_s",
             "unreachable", "sampling", "motion_s", "serpentine_motion_s"}
# The plan's lab-time estimate leaves out settling (measured only in a run): within 5 %.
LAB_ESTIMATE_REL_TOL = 0.05
REFERENCE_OFFSET_DB = 1.5


def _json(stdout: str) -> dict:
    return json.loads(stdout.strip().splitlines()[-1])


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory):
    out = tmp_path_factory.mktemp("contracts") / "run"
    result = run_cli("run", SCENARIO, "--out", out, "--no-rrd", "--json")
    assert result.returncode == 0, result.stderr
    return out


def test_plan_json_keys_and_numbers(run_dir):
    result = run_cli("plan", SCENARIO, "--json")
    assert result.returncode == 0, result.stderr
    plan = _json(result.stdout)
    assert set(plan) == PLAN_KEYS
    assert plan["points"] == plan["reachable"] == 72 and plan["coverage"] == 1.0
    assert plan["unreachable"] == [] and plan["home_fallbacks"] >= 0
    assert 0 < plan["motion_s"] == plan["serpentine_motion_s"] < plan["estimated_lab_s"]
    assert 0 < plan["planning_median_ms"] <= plan["planning_p95_ms"]
    assert plan["path_length_rad_mean"] > 0
    assert plan["sampling"]["resolves"] is False and plan["sampling"]["modes"] == 49
    measured_lab_s = max(r.lab_time_s for r in read_journal(run_dir / JOURNAL_NAME).records)
    assert plan["estimated_lab_s"] == pytest.approx(measured_lab_s, rel=LAB_ESTIMATE_REL_TOL)


def test_report_against_an_external_reference(run_dir, tmp_path):
    """A reference 1.5 dB above the twin's: report's MAE is recomputed here from the journal."""
    rows = list(csv.DictReader((run_dir / "reference.csv").open()))
    external = tmp_path / "external.csv"
    with external.open("w", newline="") as fh:
        writer = csv.writer(fh)
        writer.writerow(["phi_deg", "theta_deg", "radius_m", "power_dbm", "comment"])
        for row in rows:
            writer.writerow([row["phi_deg"], row["theta_deg"], row["radius_m"],
                             float(row["power_dbm"]) + REFERENCE_OFFSET_DB, "shifted"])
    result = run_cli("report", run_dir, "--reference", external)
    assert result.returncode == 0, result.stderr
    records = [r for r in read_journal(run_dir / JOURNAL_NAME).records if r.valid]
    by_index = {i: float(row["power_dbm"]) + REFERENCE_OFFSET_DB for i, row in enumerate(rows)}
    expected_mae = float(np.mean([abs(r.power_dbm - by_index[r.index]) for r in records]))
    metrics = json.loads((run_dir / "metrics.json").read_text())
    assert metrics["mae_db"] == pytest.approx(expected_mae, abs=1e-9)
    assert f"mae {expected_mae:.3f} dB" in result.stdout
    # The twin's own reference file is left as it was (the external one is not copied over it).
    assert list(csv.DictReader((run_dir / "reference.csv").open())) == rows


def _thin_table_iv(tmp_path) -> Path:
    thin = tmp_path / "thin"
    thin.mkdir()
    for name in TABLE_IV:
        data = tomllib.loads((SCENARIO_DIR / f"{name}.toml").read_text())
        for shell in data["grid"]["shells"]:
            shell["dphi_deg"] = 120
            shell["theta_deg"] = shell["theta_deg"][:2]
        (thin / f"{name}.toml").write_text(dump_toml(data))
    return thin


RISER = "table4_5cm_10deg"  # the one Table IV configuration on the riser rig
CALIBRATED = AsBuilt(-0.7, (0.4, -0.3, 0.2), (0.2, 0.0, -0.1), (0.3, -0.2, 0.0))


def _write_profile(path: Path, scenario_path: Path) -> Path:
    """A calibrated profile as ``calibrate`` writes it, for the rig of ``scenario_path``."""
    groups = ("chain_level", "bracket_translation", "bracket_rotation", "dut_offset")
    doc = profile_document(CALIBRATED, groups, rig_fingerprint(load_scenario(scenario_path)),
                           uncertainty={}, calibrated_from=("lab/run",),
                           created_utc="2026-12-17T00:00:00+00:00")
    path.write_text(tomli_w.dumps(doc))
    return path


def test_reproduce_through_the_cli_on_thinned_grids(tmp_path):
    thin = _thin_table_iv(tmp_path)
    profile = _write_profile(tmp_path / "riser_profile.toml", thin / f"{RISER}.toml")
    out = tmp_path / "reproduce"
    result = run_cli("reproduce", "--out", out, "--scenario-dir", thin, "--intra", "2",
                     "--days", "1", "--manual", "1", "--draws", "1", "--workers", "2", "--json",
                     "--profile", profile,
                     timeout_s=900)  # one bracket draw: the draws' statistics are test_fidelity's
    assert result.returncode == 0, result.stderr[-2000:]
    summary = _json(result.stdout)
    assert summary["out_dir"] == str(out)
    assert summary["targets"] and summary["missed"] == sum(not t["ok"] for t in summary["targets"])
    md = (out / "reproduce.md").read_text()
    assert "## Table VI" in md and "## Targets" in md
    assert "Traceback" not in result.stderr
    # The riser configuration ran in the calibrated cell, the table-rig ones on the nominal rig.
    assert json.loads((out / "reproduce.json").read_text())["settings"]["profiles"] == {
        RISER: str(profile)}
    assert f"{RISER} from `{profile}`" in md
    lab = out / "runs" / "semi_anechoic_lab"
    for name in TABLE_IV:
        ran = load_scenario(lab / name / "draw0" / "intra0" / "scenario.toml")
        if name == RISER:
            assert ran.rf.chain_level_error_db == pytest.approx(CALIBRATED.chain_level_db)
            assert ran.placement.bracket_error_m == pytest.approx(
                [x * 1e-3 for x in CALIBRATED.bracket_translation_mm])
            assert ran.placement.bracket_error_deg == pytest.approx(
                CALIBRATED.bracket_rotation_deg)
            assert ran.placement.dut_offset_m == pytest.approx(
                [x * 1e-3 for x in CALIBRATED.dut_offset_mm])
        else:
            assert ran.placement.bracket_error_m is None
            assert ran.rf.chain_level_error_db != pytest.approx(CALIBRATED.chain_level_db)


@pytest.mark.parametrize("case", ["no_rig", "same_rig_twice"])
def test_reproduce_refuses_a_profile_of_no_configuration_or_two_of_one_rig(tmp_path, case):
    thin = _thin_table_iv(tmp_path)
    riser = _write_profile(tmp_path / "riser.toml", thin / f"{RISER}.toml")
    if case == "no_rig":
        other = tmp_path / "other_rig.toml"
        other.write_text(riser.read_text().replace(rig_fingerprint(
            load_scenario(thin / f"{RISER}.toml")), "0123456789abcdef"))
        args, named = ["--profile", other], other
    else:
        again = tmp_path / "riser_again.toml"
        again.write_bytes(riser.read_bytes())
        args, named = ["--profile", riser, "--profile", again], again
    out = tmp_path / "never"
    result = run_cli("reproduce", "--out", out, "--scenario-dir", thin, "--draws", "1", *args)
    assert result.returncode == 2, result.stdout + result.stderr
    assert result.stderr.count("\n") == 1, result.stderr
    assert str(named) in result.stderr and "profile.rig_fingerprint" in result.stderr
    assert "Traceback" not in result.stderr and not out.exists()
