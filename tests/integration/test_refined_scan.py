"""A ``[grid.refine]`` campaign through the real CLI: the added points are ordinary journaled
points (complete, in the report), and a run killed while refining resumes to the same points."""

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
from raptar_twin.rf.config import RfConfig
from raptar_twin.rf.pattern_io import write_pattern_csv
from raptar_twin.rf.patterns import DutPattern, with_null

from ..cli_helpers import run_cli

pytestmark = pytest.mark.slow  # whole campaigns

BASE, BUDGET = 36, 8


@pytest.fixture(scope="module")
def refined(tmp_path_factory) -> Path:
    root = tmp_path_factory.mktemp("refined")
    write_pattern_csv(root / "null.csv",
                      with_null(DutPattern.from_config(RfConfig()), 45.0, 45.0, 30.0, 6.0))
    path = root / "refined.toml"
    path.write_text(f"""name = "refined_small"
[grid]
[[grid.shells]]
radius_m = 0.08
dphi_deg = 30
theta_deg = [0, 30, 60]
[grid.refine]
budget_points = {BUDGET}
target_db = 0.05
[rf]
dut_pattern_file = "{root / 'null.csv'}"
""")
    return path


@pytest.fixture(scope="module")
def whole(refined, tmp_path_factory):
    out = tmp_path_factory.mktemp("whole") / "run"
    result = run_cli("run", refined, "--out", out, "--seed", "2", "--no-rrd", "--json")
    assert result.returncode == 0, result.stderr[-2000:]
    return json.loads(result.stdout.strip().splitlines()[-1]), out


def _added(run_dir: Path) -> list[tuple[int, float, float]]:
    return [(r.index, r.phi_deg, r.theta_deg) for r in read_journal(run_dir / JOURNAL_NAME).records
            if r.index >= BASE and r.status == "measured"]


def test_added_points_are_journaled_complete_and_reported(whole):
    summary, run_dir = whole
    assert summary["points"] == summary["measured"] == BASE + BUDGET
    added = _added(run_dir)
    assert [i for i, _, _ in added] == list(range(BASE, BASE + BUDGET))
    completeness = json.loads((run_dir / "metrics.json").read_text())["completeness"]
    assert completeness["complete"] and completeness["expected"] == BASE + BUDGET
    report = (run_dir / "report.md").read_text()
    assert f"{BUDGET} points added after the {BASE}-point grid" in report
    for index, phi, theta in added:
        assert f"| {index} | {phi:.1f} | {theta:.1f} |" in report
    reference = (run_dir / "reference.csv").read_text().splitlines()
    assert len(reference) == 1 + BASE + BUDGET  # the added points have a reference too


def test_sigkill_while_refining_then_resume_adds_the_same_points(refined, whole, tmp_path):
    _, whole_dir = whole
    run_dir = tmp_path / "killed"
    proc = subprocess.Popen([sys.executable, "-m", "raptar_twin", "run", str(refined), "--out",
                             str(run_dir), "--seed", "2", "--no-rrd", "--json"],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    journal = run_dir / JOURNAL_NAME
    deadline = time.monotonic() + 300
    while time.monotonic() < deadline:
        if journal.exists() and journal.read_bytes().count(b"\n") >= BASE + 2:
            break
        assert proc.poll() is None, proc.stderr.read().decode()[-2000:]
        time.sleep(0.02)
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait()
    assert BASE + 2 <= journal.read_bytes().count(b"\n") < BASE + BUDGET
    status = run_cli("report", run_dir)
    assert status.returncode == 0, status.stderr[-2000:]
    metrics = json.loads((run_dir / "metrics.json").read_text())
    assert metrics["completeness"]["complete"] is False  # the refinement is not finished
    resumed = run_cli("run", refined, "--resume", run_dir, "--no-rrd", "--json")
    assert resumed.returncode == 0, resumed.stderr[-2000:]
    assert _added(run_dir) == _added(whole_dir)
    assert json.loads((run_dir / "metrics.json").read_text())["completeness"]["complete"]
