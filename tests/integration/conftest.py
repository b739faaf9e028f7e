"""Integration fixtures shared across modules."""

from __future__ import annotations

import pytest

from ..cli_helpers import run_cli

FINISHED_SCENARIO = "table4_8cm_20deg"  # 72 points


@pytest.fixture(scope="session")
def finished_8cm(tmp_path_factory):
    """One finished run of the 8 cm scenario through the CLI, with run.rrd; copy before editing."""
    run_dir = tmp_path_factory.mktemp("finished") / "run"
    result = run_cli("run", FINISHED_SCENARIO, "--out", run_dir)
    assert result.returncode == 0, result.stderr
    assert (run_dir / "run.rrd").is_file()
    return run_dir
