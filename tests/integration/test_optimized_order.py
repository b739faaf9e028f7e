"""An ``order = "optimized"`` campaign through the real CLI: planned faster than serpentine,
complete, collision checked (the physics twin stops a run on any contact), visited in the stored
tour, and resumable after a SIGKILL with the same result as an uninterrupted run."""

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

from ..cli_helpers import run_cli

pytestmark = pytest.mark.slow  # whole campaigns

POINTS = 36
METRIC_TOL_DB = 1e-6


def _json(stdout: str) -> dict:
    return json.loads(stdout.strip().splitlines()[-1])


@pytest.fixture(scope="module")
def optimized(tmp_path_factory) -> Path:
    # A 30 deg grid keeps the three campaigns short; the Table IV grids are in bench/.
    path = tmp_path_factory.mktemp("optimized") / "optimized.toml"
    path.write_text('name = "optimized_8cm_30deg"\n[grid]\norder = "optimized"\n'
                    '[[grid.shells]]\nradius_m = 0.08\ndphi_deg = 30\ntheta_deg = [0, 30, 60]\n')
    return path


@pytest.fixture(scope="module")
def whole(optimized, tmp_path_factory):
    out = tmp_path_factory.mktemp("whole") / "run"
    result = run_cli("run", optimized, "--out", out, "--seed", "3", "--no-rrd", "--json")
    assert result.returncode == 0, result.stderr[-2000:]
    return _json(result.stdout), out


def _visited(run_dir: Path) -> list[int]:
    return [r.index for r in read_journal(run_dir / JOURNAL_NAME).records]


def test_optimized_plan_and_run_are_complete_and_follow_the_tour(optimized, whole):
    planned = run_cli("plan", optimized, "--json")
    assert planned.returncode == 0, planned.stderr[-2000:]
    plan = _json(planned.stdout)
    assert plan["coverage"] == 1.0 and plan["motion_s"] < plan["serpentine_motion_s"]
    summary, run_dir = whole
    assert summary["points"] == summary["measured"] == POINTS and summary["coverage"] == 1.0
    meta = json.loads((run_dir / "meta.json").read_text())
    assert _visited(run_dir) == meta["scan_order"] != list(range(POINTS))
    metrics = json.loads((run_dir / "metrics.json").read_text())
    assert metrics["completeness"]["complete"] is True
    motion_s = sum(r.motion_s for r in read_journal(run_dir / JOURNAL_NAME).records)
    # The tour the plan promised (the scan plans from the measured joints, hence not exact).
    assert motion_s == pytest.approx(plan["motion_s"], rel=0.02)
    assert motion_s < plan["serpentine_motion_s"]


def test_sigkill_an_optimized_run_then_resume_matches_uninterrupted(optimized, whole, tmp_path):
    reference, whole_dir = whole
    run_dir = tmp_path / "killed"
    proc = subprocess.Popen([sys.executable, "-m", "raptar_twin", "run", str(optimized),
                             "--out", str(run_dir), "--seed", "3", "--no-rrd", "--json"],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    journal = run_dir / JOURNAL_NAME
    deadline = time.monotonic() + 300
    while time.monotonic() < deadline:
        if journal.exists() and journal.read_bytes().count(b"\n") >= POINTS // 3:
            break
        assert proc.poll() is None, proc.stderr.read().decode()[-2000:]
        time.sleep(0.02)
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait()
    assert 0 < journal.read_bytes().count(b"\n") < POINTS
    resumed = run_cli("run", optimized, "--resume", run_dir, "--no-rrd", "--json")
    assert resumed.returncode == 0, resumed.stderr[-2000:]
    summary = _json(resumed.stdout)
    # Each point once, in the same tour as the uninterrupted run.
    assert _visited(run_dir) == _visited(whole_dir)
    for key in ("coverage", "mae_db", "rmse_db", "pearson", "max_prx_dbm", "peak_theta_deg",
                "peak_phi_deg", "median_abs_db", "max_abs_db"):
        assert summary[key] == pytest.approx(reference[key], abs=METRIC_TOL_DB), key
