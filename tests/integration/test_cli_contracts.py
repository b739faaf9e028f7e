"""Commands a user runs, through the real CLI: ``plan --json`` keys and numbers,
``report --reference`` against an independent MAE, ``reproduce`` on thinned grids."""

from __future__ import annotations

import csv
import json
import tomllib

import numpy as np
import pytest

from raptar_twin.campaign.journal import JOURNAL_NAME, read_journal
from raptar_twin.scenario.impairments import dump_toml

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


def test_reproduce_through_the_cli_on_thinned_grids(tmp_path):
    thin = tmp_path / "thin"
    thin.mkdir()
    for name in TABLE_IV:
        data = tomllib.loads((SCENARIO_DIR / f"{name}.toml").read_text())
        for shell in data["grid"]["shells"]:
            shell["dphi_deg"] = 120
            shell["theta_deg"] = shell["theta_deg"][:2]
        (thin / f"{name}.toml").write_text(dump_toml(data))
    out = tmp_path / "reproduce"
    result = run_cli("reproduce", "--out", out, "--scenario-dir", thin, "--intra", "2",
                     "--days", "1", "--manual", "1", "--draws", "1", "--workers", "2", "--json",
                     timeout_s=900)  # one bracket draw: the draws' statistics are test_fidelity's
    assert result.returncode == 0, result.stderr[-2000:]
    summary = _json(result.stdout)
    assert summary["out_dir"] == str(out)
    assert summary["targets"] and summary["missed"] == sum(not t["ok"] for t in summary["targets"])
    md = (out / "reproduce.md").read_text()
    assert "## Table VI" in md and "## Targets" in md
    assert "Traceback" not in result.stderr
