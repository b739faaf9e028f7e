"""SIGINT and SIGTERM during a run: the point in progress finishes, the run stops before the next
with one line naming the resume command, exit 130 / 143, and the journal resumes to every point
exactly once, as the uninterrupted run would have measured them."""

from __future__ import annotations

import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from raptar_twin.campaign.journal import JOURNAL_NAME, read_journal

from ..cli_helpers import run_cli

pytestmark = pytest.mark.slow  # four campaigns

SCENARIO = "table4_8cm_20deg"
STOP_AFTER_POINTS = 10


@pytest.fixture(scope="module")
def uninterrupted(tmp_path_factory):
    run_dir = tmp_path_factory.mktemp("signals") / "whole"
    result = run_cli("run", SCENARIO, "--out", run_dir, "--no-rrd")
    assert result.returncode == 0, result.stderr
    return [r.deterministic_dict() for r in read_journal(run_dir / JOURNAL_NAME).records]


@pytest.mark.parametrize("signum,code", [(signal.SIGINT, 130), (signal.SIGTERM, 143)])
def test_a_signal_stops_the_run_naming_the_resume_command(tmp_path, uninterrupted, signum, code):
    run_dir = tmp_path / "run"
    proc = subprocess.Popen([sys.executable, "-m", "raptar_twin", "run", SCENARIO, "--out",
                             str(run_dir), "--no-rrd"], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)
    journal = run_dir / JOURNAL_NAME
    deadline = time.monotonic() + 120.0
    while time.monotonic() < deadline and proc.poll() is None:
        if journal.exists() and journal.read_bytes().count(b"\n") >= STOP_AFTER_POINTS:
            proc.send_signal(signum)
            break
        time.sleep(0.005)
    _, stderr = proc.communicate(timeout=60)
    assert proc.returncode == code, stderr
    lines = [line for line in stderr.strip().splitlines() if line]
    assert "Traceback" not in stderr
    # a notice when the signal arrives, then one error line once the point in progress is done
    assert len(lines) == 2 and "stopping after the point in progress" in lines[0], stderr
    assert signal.Signals(signum).name in lines[1] and "stopped before point" in lines[1]
    assert f"raptar-twin run {SCENARIO} --resume {run_dir}" in lines[1]
    stopped = read_journal(journal)
    assert stopped.torn_tail is None  # stopped between points, not in the middle of a write
    assert [r.index for r in stopped.records] == list(range(len(stopped.records)))
    resumed = run_cli("run", SCENARIO, "--resume", run_dir, "--no-rrd")
    assert resumed.returncode == 0, resumed.stderr
    records = read_journal(journal).records
    assert sorted(r.index for r in records) == list(range(72))
    assert [r.deterministic_dict() for r in sorted(records, key=lambda r: r.index)] == \
        sorted(uninterrupted, key=lambda r: r["index"])


def test_a_signal_stops_a_recording_run_and_the_resumed_recording_is_whole(tmp_path,
                                                                            uninterrupted):
    """With run.rrd written (the recorder's relay thread running) SIGTERM still stops the run
    at once, and the resumed run's recording is a whole, verified file."""
    run_dir = tmp_path / "run"
    proc = subprocess.Popen([sys.executable, "-m", "raptar_twin", "run", SCENARIO, "--out",
                             str(run_dir)], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True)
    journal = run_dir / JOURNAL_NAME
    deadline = time.monotonic() + 120.0
    while time.monotonic() < deadline and proc.poll() is None:
        if journal.exists() and journal.read_bytes().count(b"\n") >= STOP_AFTER_POINTS:
            proc.send_signal(signal.SIGTERM)
            sent_at = time.monotonic()
            break
        time.sleep(0.005)
    _, stderr = proc.communicate(timeout=60)
    assert proc.returncode == 143, stderr
    assert time.monotonic() - sent_at < 10.0  # the point in progress, then the stop
    assert "Traceback" not in stderr
    resumed = run_cli("run", SCENARIO, "--resume", run_dir)
    assert resumed.returncode == 0, resumed.stderr
    records = read_journal(journal).records
    assert [r.deterministic_dict() for r in sorted(records, key=lambda r: r.index)] == \
        sorted(uninterrupted, key=lambda r: r["index"])
    exe = shutil.which("rerun") or str(Path(sys.executable).parent / "rerun")
    verified = subprocess.run([exe, "rrd", "verify", str(run_dir / "run.rrd")],
                              capture_output=True, text=True, timeout=120)
    assert verified.returncode == 0, verified.stderr
