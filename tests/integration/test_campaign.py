"""End to end on the twin: the real CLI, the real PXA driver over TCP to the virtual PXA, MuJoCo
physics, OMPL planning; run directories, regression bands, determinism and crash safety."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from raptar_twin.campaign.journal import JOURNAL_NAME, read_journal
from raptar_twin.scenario.expect_spec import BAND_METRICS
from raptar_twin.scenario.loader import load_scenario

from ..cli_helpers import run_cli
from ..conftest import TABLE_IV, scenario_path

pytestmark = pytest.mark.slow  # whole campaigns; `-m 'not slow'` is the fast set

RUN_FILES = ("scenario.toml", "meta.json", "journal.jsonl", "scan.csv", "metrics.json",
             "report.md", "reference.csv", "run.rrd")
METRIC_TOL_DB = 1e-6  # resumed vs uninterrupted: per-point seeding makes them equal


def _last_json(stdout: str) -> dict:
    return json.loads(stdout.strip().splitlines()[-1])


def _run(scenario: str, out: Path, *extra: str) -> dict:
    result = run_cli("run", scenario_path(scenario), "--out", out, "--json", *extra)
    assert result.returncode == 0, result.stderr[-2000:]
    assert "Traceback" not in result.stderr
    return _last_json(result.stdout)


@pytest.fixture(scope="module")
def table_iv_runs(tmp_path_factory):
    root = tmp_path_factory.mktemp("table_iv")
    return {name: (_run(name, root / name), root / name) for name in sorted(TABLE_IV)}


@pytest.mark.parametrize("name", sorted(TABLE_IV))
def test_table_iv_scenario_runs_end_to_end_inside_its_bands(table_iv_runs, name):
    summary, run_dir = table_iv_runs[name]
    for f in RUN_FILES:
        assert (run_dir / f).is_file() and (run_dir / f).stat().st_size > 0, f
    assert list((run_dir / "plots").glob("*.png"))
    assert summary["points"] == TABLE_IV[name] and summary["measured"] == TABLE_IV[name]
    assert summary["coverage"] == 1.0
    expect = load_scenario(scenario_path(name)).expect
    assert {m for m, _, _ in expect.bands} == set(BAND_METRICS)  # two-sided, every metric
    assert expect.violations(summary) == []
    # The bands are tight enough to catch a 0.3 dB MAE regression and a 1 dB level shift.
    worse = dict(summary, mae_db=summary["mae_db"] + 0.3)
    assert any(v.startswith("mae_db") for v in expect.violations(worse))
    louder = dict(summary, max_prx_dbm=summary["max_prx_dbm"] + 1.0)
    assert any(v.startswith("max_prx_dbm") for v in expect.violations(louder))
    records = read_journal(run_dir / JOURNAL_NAME).records
    assert sorted(r.index for r in records) == list(range(TABLE_IV[name]))
    assert all(r.probe_position_true_m is not None and r.settle_s > 0 for r in records)
    # The journal records the lab timeline, not the seconds the dry run took.
    assert summary["estimated_lab_s"] > 20.0 * TABLE_IV[name] > summary["wall_s"]
    meta = json.loads((run_dir / "meta.json").read_text())
    assert meta["rig"]["as_built"]["calibration_error"] and meta["backends"]["analyzer_resource"]
    assert meta["backends"]["analyzer_resource"].startswith("TCPIP0::127.0.0.1::")


def _deterministic_lines(run_dir: Path) -> list[dict]:
    return [r.deterministic_dict() for r in read_journal(run_dir / JOURNAL_NAME).records]


def test_same_seed_gives_identical_journals_and_new_noise_seed_repeats_within_band(tmp_path):
    name = "table4_8cm_20deg"
    _run(name, tmp_path / "a", "--seed", "7", "--no-rrd")
    _run(name, tmp_path / "b", "--seed", "7", "--no-rrd")
    _run(name, tmp_path / "c", "--seed", "8", "--no-rrd")
    a, b = _deterministic_lines(tmp_path / "a"), _deterministic_lines(tmp_path / "b")
    assert a == b
    c = _deterministic_lines(tmp_path / "c")
    assert [r["power_dbm"] for r in a] != [r["power_dbm"] for r in c]
    result = run_cli("compare", tmp_path / "a", tmp_path / "c", "--json")
    assert result.returncode == 0, result.stderr
    comparison = _last_json(result.stdout)
    band = load_scenario(scenario_path(name)).expect.repeat_mae_db_max
    assert comparison["points_compared"] == 72
    assert 0.0 < comparison["mae_db"] <= band


def test_sigkill_mid_campaign_then_resume_matches_uninterrupted(tmp_path):
    name = "table4_5cm_10deg"
    total = TABLE_IV[name]
    reference = _run(name, tmp_path / "whole", "--seed", "3", "--no-rrd")
    run_dir = tmp_path / "killed"
    proc = subprocess.Popen([sys.executable, "-m", "raptar_twin", "run", str(scenario_path(name)),
                             "--out", str(run_dir), "--seed", "3", "--no-rrd", "--json"],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    journal = run_dir / JOURNAL_NAME
    deadline = time.monotonic() + 300
    while time.monotonic() < deadline:
        if journal.exists() and journal.read_bytes().count(b"\n") >= total // 3:
            break
        assert proc.poll() is None, proc.stderr.read().decode()[-2000:]
        time.sleep(0.02)
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait()
    done_before = journal.read_bytes().count(b"\n")
    assert 0 < done_before < total
    resumed = run_cli("run", scenario_path(name), "--resume", run_dir, "--no-rrd", "--json")
    assert resumed.returncode == 0, resumed.stderr[-2000:]
    summary = _last_json(resumed.stdout)
    text = journal.read_text()
    assert text.endswith("\n")
    records = read_journal(journal).records
    assert sorted(r.index for r in records) == list(range(total))  # each point exactly once
    for key in ("coverage", "mae_db", "rmse_db", "pearson", "max_prx_dbm", "peak_theta_deg",
                "peak_phi_deg", "median_abs_db", "max_abs_db"):
        assert summary[key] == pytest.approx(reference[key], abs=METRIC_TOL_DB), key


def test_resume_refuses_a_different_scenario(tmp_path):
    _run("table4_8cm_20deg", tmp_path / "r", "--no-rrd")
    result = run_cli("run", scenario_path("table4_4cm_15deg"), "--resume", tmp_path / "r")
    assert result.returncode == 2
    assert "scenario_hash" in result.stderr and len(result.stderr.strip().splitlines()) == 1
