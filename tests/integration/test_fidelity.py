"""Twin fidelity end to end: the corner-reflector self-test (passes on the rig as declared, fails
for a bracket mounted 10 deg off its declared yaw) and ``reproduce`` with its repeatability
protocol on thinned Table IV grids (real twin campaigns on a LocalCluster)."""

from __future__ import annotations

import itertools
import json
import tomllib
from pathlib import Path

import numpy as np
import pytest
from scipy.stats import spearmanr

import raptar_twin.backends.twin as twin
from raptar_twin.campaign.journal import JOURNAL_NAME, read_journal
from raptar_twin.scenario.grid import nominal_probe_poses, scan_points
from raptar_twin.scenario.impairments import (
    CHAIN_LEVEL_ERROR_DB,
    MANUAL_PROBE_STATION,
    SEMI_ANECHOIC_LAB,
    dump_toml,
)
from raptar_twin.scenario.loader import load_scenario
from raptar_twin.studies.fidelity import (
    FIGURE_ROLES,
    LABELS,
    PAPER,
    TABLE_IV,
    mae_at_level,
    scan_errors,
)
from raptar_twin.studies.reproduce import ReproduceOptions, run_reproduce
from raptar_twin.studies.reproduce_report import MISSING_EFFECT
from raptar_twin.studies.selftest import (
    bracket_mounting_error,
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
    # The bracket estimate comes with its uncertainty, from the sub-grid peak fit.
    bracket = summary["bracket"]
    assert 0.0 < bracket["yaw_sigma_deg"] < 0.5 and 0.0 < bracket["pitch_sigma_deg"] < 0.5
    assert bracket["peak"]["points"] >= 12 and 0.0 < bracket["peak"]["theta_sigma_deg"] < 0.5
    assert abs(bracket["peak"]["theta_deg"] - 30.0) < 2.5
    assert "bracket yaw" in summary["bracket_message"]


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
    # ... and says by how much, although the readings around the maximum form no single peak
    # (points reached with the probe rolled 180 deg see the swing mirrored).
    e = result.bracket
    assert e is not None and e.peak is None, result.bracket_message
    assert abs(e.yaw_deg - WRONG_YAW_DEG) <= min(2.0 * e.yaw_sigma_deg, 0.5)
    assert abs(e.pitch_deg) <= 0.3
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


# Brackets turned about the flange axis (yaw) and its y axis (pitch) inside the +-1 deg
# tolerance, each scanned with its own noise seed: the self-test recovers both angles.
KNOWN_BRACKETS = ((1.0, -0.8, 2), (-0.6, 0.5, 3))  # (yaw deg, pitch deg, noise seed)
ESTIMATE_BOUND_DEG = 0.25  # absolute, besides the estimate's own two sigma


@pytest.mark.parametrize(("yaw_deg", "pitch_deg", "seed"), KNOWN_BRACKETS)
def test_selftest_estimates_the_bracket_yaw_and_pitch_within_its_two_sigma(
        tmp_path, monkeypatch, yaw_deg, pitch_deg, seed):
    scenario = load_scenario(SELFTEST)
    error = bracket_mounting_error(scenario, yaw_deg, pitch_deg)
    monkeypatch.setattr(twin, "draw_calibration_error", lambda *args: error)
    result, run_dir = run_selftest(scenario, out=tmp_path / "known", seed=seed)
    meta = json.loads((run_dir / "meta.json").read_text())
    assert meta["rig"]["as_built"]["calibration_error"]["euler_deg"] == list(error.euler_deg)
    e = result.bracket
    assert e is not None, result.bracket_message
    for estimate, sigma, truth in ((e.yaw_deg, e.yaw_sigma_deg, yaw_deg),
                                   (e.pitch_deg, e.pitch_sigma_deg, pitch_deg)):
        assert 0.0 < sigma < 0.2
        assert abs(estimate - truth) <= 2.0 * sigma
        assert abs(estimate - truth) <= ESTIMATE_BOUND_DEG
    # The same run read back from its directory gives the same estimate.
    assert check_run(run_dir).bracket == e


# The reproduce protocol over bracket draws is a study of minutes: `pytest -m extended`
# (reproduce through the CLI stays in the default set, test_cli_contracts).
STUDY = pytest.mark.extended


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


DRAWS = 2  # the shipped default is 10; two already make every figure a spread over brackets


@pytest.fixture(scope="module")
def reproduced(thin_scenario_dir, tmp_path_factory):
    out = tmp_path_factory.mktemp("reproduce")
    result = run_reproduce(out, ReproduceOptions(scenario_dir=thin_scenario_dir, n_intra=2,
                                                 n_days=2, n_manual=1, n_draws=DRAWS, seed=5,
                                                 workers=2))
    return result, out


@STUDY
def test_reproduce_runs_both_profiles_and_the_repeatability_protocol_per_bracket_draw(reproduced):
    result, out = reproduced
    assert set(result.automated) == set(result.manual) == set(TABLE_IV)
    for name in TABLE_IV:
        auto = result.automated[name]
        assert auto.draws == DRAWS == len(auto.per_draw) and auto.trials == 2 * DRAWS
        assert auto.profile == SEMI_ANECHOIC_LAB.name
        assert [(r["draw"], r["label"]) for r in auto.runs] == \
            [(k, label) for k in range(DRAWS) for label in ("intra0", "intra1", "day1")]
        for draw in auto.per_draw:
            assert 0.0 < draw.repeatability_db < REPEAT_MAE_DB_MAX
            assert 0.0 < draw.day_to_day_db < REPEAT_MAE_DB_MAX
            intra = [r["mae_db"] for r in draw.runs if r["label"].startswith("intra")]
            assert draw.metrics["mae_db"] == pytest.approx(sum(intra) / 2, abs=1e-12)
        # Every figure is the mean and the spread over the draws.
        per = [d.metrics["mae_db"] for d in auto.per_draw]
        assert auto.metrics["mae_db"] == pytest.approx(np.mean(per), abs=1e-12)
        assert auto.metrics_std["mae_db"] == pytest.approx(np.std(per), abs=1e-12)
        assert auto.repeatability_std_db == pytest.approx(
            np.std([d.repeatability_db for d in auto.per_draw]), abs=1e-12)
        assert result.manual[name].profile == MANUAL_PROBE_STATION.name
        metas = {}
        for k in range(DRAWS):
            base = out / "runs" / SEMI_ANECHOIC_LAB.name / name / f"draw{k}"
            for label in ("intra0", "intra1", "day1"):
                metas[k, label] = json.loads((base / label / "meta.json").read_text())
            # The run directory says which bracket it had, and is self-contained.
            text = (base / "intra0" / "scenario.toml").read_text()
            assert f"bracket_seed = {k}" in text and "near_field_enabled = true" in text
        built = {key: m["rig"]["as_built"] for key, m in metas.items()}
        for k in range(DRAWS):
            # Same day: same as-built rig; next day: the same bracket, a re-seated DUT.
            assert built[k, "intra0"] == built[k, "intra1"]
            assert built[k, "intra0"]["calibration_error"] == built[k, "day1"]["calibration_error"]
            assert built[k, "intra0"]["day_installation"] != built[k, "day1"]["day_installation"]
            assert metas[k, "intra0"]["seed"] != metas[k, "intra1"]["seed"]
        # Another draw is another bracket (and other noise seeds), within the tolerance.
        assert built[0, "intra0"]["calibration_error"] != built[1, "intra0"]["calibration_error"]
        assert metas[0, "intra0"]["seed"] != metas[1, "intra0"]["seed"]
        for k in range(DRAWS):
            error = built[k, "intra0"]["calibration_error"]
            assert max(map(abs, error["translation_m"])) <= 0.002
            assert max(map(abs, error["euler_deg"])) <= 1.0


@STUDY
def test_reproduce_targets_count_the_draws_that_pass(reproduced):
    result, _ = reproduced
    for t in result.targets:
        assert t.draws == DRAWS and 0 <= t.draws_ok <= DRAWS
    mae = [t for t in result.targets if t.name.startswith("MAE")]
    for t in mae:
        each = [d.metrics["mae_db"] for d in result.automated[t.config].per_draw]
        assert t.draws_ok == sum(abs(v - PAPER[t.config].mae_db) <= 0.3 for v in each)
        assert t.twin_std == pytest.approx(np.std(each), abs=1e-12)


@STUDY
def test_held_out_configurations_are_predicted_from_a_level_fitted_on_the_other_two(reproduced):
    result, out = reproduced
    held = result.held_out
    assert len(held.splits) == 6
    assert {frozenset(sp.fitted) for sp in held.splits} == \
        {frozenset(p) for p in itertools.combinations(TABLE_IV, 2)}
    scans = {n: [scan_errors(r["run_dir"]) for r in result.automated[n].runs
                 if r["label"].startswith("intra")] for n in TABLE_IV}
    for n in TABLE_IV:
        # Unshifted, the re-levelled MAE is the runs' own MAE (the same errors, the same mean;
        # reference.csv holds the reference to 1e-8 dB).
        assert mae_at_level(scans[n], 0.0) == pytest.approx(result.automated[n].metrics["mae_db"],
                                                            abs=1e-6)
        assert held.twin_mae_db[n] == pytest.approx(mae_at_level(scans[n], 0.0), abs=1e-12)
    for sp in held.splits:
        assert set(sp.fitted) | set(sp.held_out) == set(TABLE_IV)
        shift = sp.level_db - CHAIN_LEVEL_ERROR_DB

        def cost(d, sp=sp):
            return sum((mae_at_level(scans[n], d) - PAPER[n].mae_db) ** 2 for n in sp.fitted)

        # A least-squares fit on the two fitted configurations only: no nearby level on the
        # profile's side of the reference (mean error <= 0) does better.
        pooled = np.concatenate([e for n in sp.fitted for e in scans[n]])
        assert float(np.mean(pooled + shift)) <= 1e-9
        neighbours = [d for d in (shift - 0.01, shift + 0.01) if np.mean(pooled + d) <= 0]
        assert all(cost(shift) <= cost(d) + 1e-12 for d in neighbours)
        for n, pred, miss, base_miss in zip(sp.held_out, sp.predicted_mae_db, sp.twin_error_db,
                                            sp.baseline_error_db):
            assert pred == pytest.approx(mae_at_level(scans[n], shift), abs=1e-12)
            assert miss == pytest.approx(abs(pred - PAPER[n].mae_db), abs=1e-12)
            assert sp.baseline_mae_db == pytest.approx(
                np.mean([PAPER[f].mae_db for f in sp.fitted]))
            assert base_miss == pytest.approx(abs(sp.baseline_mae_db - PAPER[n].mae_db), abs=1e-12)
    twin = [e for sp in held.splits for e in sp.twin_error_db]
    assert held.twin_rms_db == pytest.approx(float(np.sqrt(np.mean(np.square(twin)))), abs=1e-12)
    assert held.spearman == pytest.approx(
        spearmanr([held.twin_mae_db[n] for n in TABLE_IV],
                  [PAPER[n].mae_db for n in TABLE_IV]).statistic, abs=1e-12)
    assert len(held.per_draw_twin_rms_db) == DRAWS
    md = (out / "reproduce.md").read_text()
    assert "## Held-out configurations" in md and f"{held.twin_rms_db:.3f} dB" in md
    verdict = ("beats the constant baseline" if held.beats_baseline
               else "does not beat the constant baseline")
    assert verdict in md
    if not held.beats_baseline:
        assert MISSING_EFFECT[:60] in md  # the report names what the physics lacks
    data = json.loads((out / "reproduce.json").read_text())
    assert data["held_out"]["beats_baseline"] is held.beats_baseline
    assert len(data["held_out"]["splits"]) == 6


@STUDY
def test_every_reproduced_figure_is_labelled_input_or_output(reproduced):
    _, out = reproduced
    md = (out / "reproduce.md").read_text()
    assert "## Inputs and outputs" in md
    data = json.loads((out / "reproduce.json").read_text())
    assert set(data["roles"]) == set(FIGURE_ROLES)
    assert {r["role"] for r in data["roles"].values()} == {"input", "output"}
    # Every column of Tables V-VII has its label.
    assert {"mae_db", "rmse_db", "pearson", "snr_db", "max_prx_dbm", "peak_theta_deg",
            "median_abs_db", "max_abs_db", "repeatability_db", "day_to_day_db"} <= set(FIGURE_ROLES)
    assert data["roles"]["repeatability_db"]["role"] == "input"  # sized to the published value
    assert data["roles"]["pearson"]["role"] == "output"


def test_reproduce_refuses_zero_draws_in_one_line_and_writes_nothing(tmp_path):
    out = tmp_path / "never"
    result = run_cli("reproduce", "--draws", "0", "--out", out)
    assert result.returncode == 2, result.stdout + result.stderr
    assert result.stderr.count("\n") == 1 and "draws" in result.stderr
    assert "Traceback" not in result.stderr and not out.exists()


@STUDY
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
    assert md.count("| ok | ") + md.count("| MISSED | ") == n_targets
    for t in result.targets:
        if not t.ok:
            assert t.reason and t.reason[:40] in md
    data = json.loads((out / "reproduce.json").read_text())
    assert set(data["automated"]) == set(TABLE_IV) and len(data["targets"]) == n_targets
    assert data["paper"]["table4_4cm_15deg"]["mae_db"] == PAPER["table4_4cm_15deg"].mae_db
