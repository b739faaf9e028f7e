"""Every kind of file a study writes goes through the package's one writer: under umask 022 it
is mode 0644 (not mkstemp's 0600), and no temporary file is left beside it."""

from __future__ import annotations

import os
import stat
from pathlib import Path

import numpy as np
import pytest

from raptar_twin.scenario.as_built import AsBuilt
from raptar_twin.studies.dwell import DwellRow, DwellStudyResult, write_dwell_outputs
from raptar_twin.studies.replay import ReplayPoint, ReplayResult, write_replay
from raptar_twin.studies.reproduce_report import write_reproduce_report
from raptar_twin.studies.reproduce_result import ReproduceResult
from raptar_twin.studies.sweep import ALL, IDEAL, BudgetRow, SweepResult, write_sweep_outputs


@pytest.fixture
def umask_022():
    old = os.umask(0o022)
    try:
        yield
    finally:
        os.umask(old)


def _modes(directory: Path) -> dict[str, int]:
    return {p.relative_to(directory).as_posix(): stat.S_IMODE(p.stat().st_mode)
            for p in directory.rglob("*") if p.is_file()}


def _budget_row(label: str) -> BudgetRow:
    return BudgetRow(label, 2, 1.0, 0.1, 1.2, 0.1, 0.99, 0.001, 0.2, 0.2, 0.001)


def test_sweep_outputs_are_0644(tmp_path, umask_022):
    rows = tuple(_budget_row(label) for label in (IDEAL, "bracket", ALL))
    write_sweep_outputs(SweepResult("s", "semi_anechoic_lab", 2, 0, rows, (), tmp_path), tmp_path)
    assert _modes(tmp_path) == {"sweep.json": 0o644, "sweep.md": 0o644, "sweep.png": 0o644}


def test_dwell_study_outputs_are_0644(tmp_path, umask_022):
    rows = (DwellRow("fixed 1 s", 1.0, 2, 600.0, 1.0, 1.0, 1.2, 0.1, 0.2, 0.05),
            DwellRow("adaptive", None, 2, 400.0, 0.8, 2.0, 1.3, 0.1, 0.25, 0.05))
    write_dwell_outputs(DwellStudyResult("s", 2, 0, 0, rows, (), tmp_path), tmp_path)
    assert _modes(tmp_path) == {"dwell_study.json": 0o644, "dwell_study.md": 0o644,
                                "dwell_study.png": 0o644}


def test_reproduce_report_is_0644(tmp_path, umask_022):
    settings = {"n_intra": 2, "n_days": 2, "n_manual": 1, "n_draws": 1, "seed": 0, "day": 0,
                "scenarios": [], "extra": {}, "profiles": {}}
    write_reproduce_report(ReproduceResult({}, {}, (), settings), tmp_path)
    assert _modes(tmp_path) == {"reproduce.json": 0o644, "reproduce.md": 0o644}


def test_replay_outputs_are_0644(tmp_path, umask_022):
    points = tuple(ReplayPoint(i, 30.0 * i, 10.0, 0.08, -30.0, -30.1, 0.1, -30.2, 0.2, 0.1, 1.0,
                               False, 0.1, 0.05) for i in range(4))
    write_replay(ReplayResult(tmp_path, "s", AsBuilt(), "scenario", 3.0, points))
    assert _modes(tmp_path) == {"replay.csv": 0o644, "replay.json": 0o644,
                                "plots/replay_residuals.png": 0o644}


def test_a_calibrated_profile_is_0644(tmp_path, umask_022):
    from raptar_twin.studies.calibrate import CalibrationResult, write_profile

    result = CalibrationResult(("run",), ("chain_level",), (), (), (), AsBuilt(), 10, 1.0, 0.5,
                               0.4, 0.4, 0.3, (), "rig")
    write_profile(result, tmp_path / "calibrated_profile.toml")
    assert _modes(tmp_path) == {"calibrated_profile.toml": 0o644}


def test_a_study_figure_is_written_whole_and_0644(tmp_path, umask_022):
    from matplotlib.figure import Figure

    from raptar_twin.studies.figure_files import save_figure

    fig = Figure()
    fig.add_subplot().plot(np.arange(3))
    save_figure(fig, tmp_path / "plots" / "f.png")
    assert (tmp_path / "plots" / "f.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert _modes(tmp_path) == {"plots/f.png": 0o644}
