"""Twin fidelity end to end: the corner-reflector self-test (passes on the rig as declared, fails
for a bracket mounted 10 deg off its declared yaw) and ``reproduce`` with its repeatability
protocol on thinned Table IV grids (real twin campaigns on a LocalCluster)."""

from __future__ import annotations

import json
import tomllib
from pathlib import Path

import numpy as np
import pytest

import raptar_twin.backends.twin as twin
from raptar_twin.campaign.journal import JOURNAL_NAME, read_journal
from raptar_twin.scenario.grid import nominal_probe_poses, scan_points
from raptar_twin.scenario.impairments import (
    MANUAL_PROBE_STATION,
    SEMI_ANECHOIC_LAB,
    dump_toml,
)
from raptar_twin.scenario.spec import load_scenario
from raptar_twin.studies.fidelity import LABELS, PAPER, TABLE_IV, run_reproduce
from raptar_twin.studies.selftest import (
    bracket_yaw_mounting_error,
    check_run,
    run_selftest,
)

from ..cli_helpers import run_cli
from ..conftest import SCENARIO_DIR

pytestmark = pytest.mark.slow  # whole campaigns; `-m 'not slow'` is the fast set

SELFTEST = SCENARIO_DIR / "selftest_corner_reflector.toml"
WRONG_YAW_DEG = 10.0
# Thinned grids: each Table IV radius and rig, 4 phi x 3 theta = 12 points.
THIN_DPHI_DEG = 90.0
THIN_RINGS = 3
REPEAT_MAE_DB_MAX = 0.5
# 10 deg about the flange axis swings the horn (49.5 mm off-axis) by 2 * 49.5 * sin(5 deg) = 8.6 mm.
MISPLACED_MM = (7.0, 10.5)  # a repeat scan on the twin differs by receiver/drift noise, not dB


def test_selftest_passes_on_the_rig_as_declared(tmp_path):
    out = tmp_path / "ok"
    result = run_cli("selftest", SELFTEST, "--out", out, "--json")
    assert result.returncode == 0, result.stderr[-3000:]
    summary = json.loads(result.stdout.strip().splitlines()[-1])
    assert summary["ok"] is True
    assert (summary["expected_phi_deg"], summary["expected_theta_deg"]) == (0.0, 30.0)
    assert summary["theta_steps"] <= 1.0 and summary["phi_steps"] <= 1.0
    assert check_run(out).ok


def test_selftest_detects_a_bracket_mounted_10_deg_off_its_declared_yaw(tmp_path, monkeypatch):
    scenario = load_scenario(SELFTEST)
    error = bracket_yaw_mounting_error(scenario, WRONG_YAW_DEG)
    # The cell as built: the whole bracket turned 10 deg about the flange axis (horn offset
    # included) while the nominal rig the controller plans with still says -100 deg.
    monkeypatch.setattr(twin, "draw_calibration_error", lambda *args: error)
    result, run_dir = run_selftest(scenario, out=tmp_path / "wrong")
    assert run_dir == tmp_path / "wrong"
    assert result.ok is False
    assert max(result.theta_steps, result.phi_steps) > 1.0
    meta = json.loads((tmp_path / "wrong" / "meta.json").read_text())
    assert meta["rig"]["as_built"]["calibration_error"]["euler_deg"][0] == WRONG_YAW_DEG
    # The probe really was elsewhere: ~9 mm across the boresight at every point.
    records = read_journal(tmp_path / "wrong" / JOURNAL_NAME).records
    assert len(records) == 168 and all(r.valid for r in records)
    nominal = {p.index: T[:3, 3] for p, T in zip(scan_points(scenario.grid),
                                                   nominal_probe_poses(scenario))}
    miss_mm = [1e3 * float(np.linalg.norm(np.array(r.probe_position_true_m) - nominal[r.index]))
               for r in records]
    assert MISPLACED_MM[0] < float(np.mean(miss_mm)) < MISPLACED_MM[1]


@pytest.fixture(scope="module")
def thin_scenario_dir(tmp_path_factory) -> Path:
    d = tmp_path_factory.mktemp("thin_table_iv")
    for name in TABLE_IV:
        data = tomllib.loads((SCENARIO_DIR / f"{name}.toml").read_text())
        for shell in data["grid"]["shells"]:
            shell["dphi_deg"] = THIN_DPHI_DEG
            shell["theta_deg"] = shell["theta_deg"][:THIN_RINGS]
        (d / f"{name}.toml").write_text(dump_toml(data))
    return d


@pytest.fixture(scope="module")
def reproduced(thin_scenario_dir, tmp_path_factory):
    out = tmp_path_factory.mktemp("reproduce")
    result = run_reproduce(out, scenario_dir=thin_scenario_dir, n_intra=2, n_days=2, n_manual=1,
                           seed=5, workers=2)
    return result, out


def test_reproduce_runs_both_profiles_and_the_repeatability_protocol(reproduced):
    result, out = reproduced
    assert set(result.automated) == set(result.manual) == set(TABLE_IV)
    for name in TABLE_IV:
        auto = result.automated[name]
        assert auto.trials == 2 and auto.profile == SEMI_ANECHOIC_LAB.name
        assert [r["label"] for r in auto.runs] == ["intra0", "intra1", "day1"]
        assert 0.0 < auto.repeatability_db < REPEAT_MAE_DB_MAX
        assert 0.0 < auto.day_to_day_db < REPEAT_MAE_DB_MAX
        intra = [r["mae_db"] for r in auto.runs if r["label"].startswith("intra")]
        assert auto.metrics["mae_db"] == pytest.approx(sum(intra) / 2, abs=1e-12)
        assert result.manual[name].profile == MANUAL_PROBE_STATION.name
        # Same day: same as-built rig; next day: the fixed bracket, a re-seated DUT.
        base = out / "runs" / SEMI_ANECHOIC_LAB.name / name
        metas = {k: json.loads((base / k / "meta.json").read_text()) for k in ("intra0", "intra1", "day1")}
        built = {k: m["rig"]["as_built"] for k, m in metas.items()}
        assert built["intra0"] == built["intra1"]
        assert built["intra0"]["calibration_error"] == built["day1"]["calibration_error"]
        assert built["intra0"]["day_installation"] != built["day1"]["day_installation"]
        assert metas["intra0"]["seed"] != metas["intra1"]["seed"]
        scenario_text = (base / "intra0" / "scenario.toml").read_text()
        assert "near_field_enabled = true" in scenario_text  # the run dir is self-contained


def test_reproduce_report_puts_the_twin_beside_the_paper(reproduced):
    result, out = reproduced
    md = (out / "reproduce.md").read_text()
    for heading in ("## Table V", "## Table VI", "## Table VII", "## Manual baseline",
                    "## Targets", "## Profiles"):
        assert heading in md
    for name in TABLE_IV:
        assert LABELS[name] in md
        p = PAPER[name]
        assert f"/ {p.mae_db:.2f} (" in md and f"/ {p.manual_mae_db:.2f} (" in md
    n_targets = 4 * len(TABLE_IV) + 1
    assert len(result.targets) == n_targets
    assert md.count("| ok |") + md.count("| MISSED |") == n_targets
    for t in result.targets:
        if not t.ok:
            assert t.reason and t.reason[:40] in md
    data = json.loads((out / "reproduce.json").read_text())
    assert set(data["automated"]) == set(TABLE_IV) and len(data["targets"]) == n_targets
    assert data["paper"]["table4_4cm_15deg"]["mae_db"] == PAPER["table4_4cm_15deg"].mae_db
