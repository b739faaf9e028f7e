"""A disk that fills during a run: the run stops within 5 s of the disk filling, with one line
naming the file and the resume command and the environment's exit code (5, not bad input); the
journal is intact; once space is freed, the resumed run completes to exactly the uninterrupted
run's measurements, with a whole recording.

The run directory lives on a 1 MiB tmpfs mounted for the test (the recording of the 72-point
run is ~3 MB, so the disk fills mid-scan); where mounting is not allowed the test is skipped.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import time
from pathlib import Path

import pytest

from raptar_twin.campaign.journal import JOURNAL_NAME, read_journal
from raptar_twin.exit_codes import EXIT_ENVIRONMENT

from ..cli_helpers import run_cli

pytestmark = pytest.mark.slow  # two campaigns

SCENARIO = "table4_8cm_20deg"  # finished_8cm's scenario: 72 points, default seed and day
STOP_WITHIN_S = 5.0
FULL_BELOW_BYTES = 64 << 10  # less than this free: the disk is full for every write we make


def _mount_tmpfs(where: Path, size: str) -> None:
    where.mkdir(parents=True, exist_ok=True)
    if os.geteuid() != 0 or shutil.which("mount") is None:
        pytest.skip("mounting a tmpfs needs root and mount(8)")
    result = subprocess.run(["mount", "-t", "tmpfs", "-o", f"size={size}", "tmpfs", str(where)],
                            capture_output=True, text=True)
    if result.returncode != 0:
        pytest.skip(f"mount is not allowed here: {result.stderr.strip()}")


@pytest.fixture
def small_disk(tmp_path):
    disk = tmp_path / "disk"
    _mount_tmpfs(disk, "1m")
    yield disk
    subprocess.run(["umount", "-l", str(disk)], capture_output=True)


def _free_bytes(path: Path) -> int:
    st = os.statvfs(path)
    return st.f_bavail * st.f_frsize


def _run_until_it_stops(disk: Path, run_dir: Path) -> tuple[subprocess.CompletedProcess, float]:
    """The run on the small disk; (its result, seconds from the disk filling to its exit)."""
    proc = subprocess.Popen([sys.executable, "-m", "raptar_twin", "run", SCENARIO, "--out",
                             str(run_dir)], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True)
    full_at = None
    deadline = time.monotonic() + 300.0
    while proc.poll() is None and time.monotonic() < deadline:
        if full_at is None and _free_bytes(disk) < FULL_BELOW_BYTES:
            full_at = time.monotonic()
        if full_at is not None and time.monotonic() - full_at > 60.0:
            break  # hung: killed below, and the delay fails the test
        time.sleep(0.01)
    delay_s = time.monotonic() - full_at if full_at is not None else float("nan")
    if proc.poll() is None:
        proc.kill()
    stdout, stderr = proc.communicate(timeout=30)
    assert full_at is not None, "the disk never filled: the test's disk is too large"
    return subprocess.CompletedProcess(proc.args, proc.returncode, stdout, stderr), delay_s


def test_a_full_disk_stops_the_run_at_once_and_the_resume_completes_exactly(
        small_disk, finished_8cm):
    run_dir = small_disk / "run"
    t0 = time.monotonic()
    stopped, delay_s = _run_until_it_stops(small_disk, run_dir)
    assert stopped.returncode == EXIT_ENVIRONMENT, stopped.stderr
    assert delay_s < STOP_WITHIN_S, f"stopped {delay_s:.1f} s after the disk filled"
    assert time.monotonic() - t0 < 240.0
    lines = [line for line in stopped.stderr.splitlines() if line.strip()]
    assert len(lines) == 1 and "Traceback" not in stopped.stderr, stopped.stderr
    line = lines[0]
    assert line.startswith("error: ") and "No space left on device" in line, line
    assert str(run_dir) in line and ("run.rrd" in line or JOURNAL_NAME in line), line
    assert f"raptar-twin run {SCENARIO} --resume {run_dir}" in line, line

    journal = read_journal(run_dir / JOURNAL_NAME)  # intact: every line parses and checks
    done = [r.index for r in journal.records]
    assert 0 < len(done) < 72 and done == list(range(len(done)))

    subprocess.run(["mount", "-o", "remount,size=64m", str(small_disk)], check=True)
    resumed = run_cli("run", SCENARIO, "--resume", run_dir)
    assert resumed.returncode == 0, resumed.stderr
    records = read_journal(run_dir / JOURNAL_NAME).records
    assert sorted(r.index for r in records) == list(range(72))
    uninterrupted = read_journal(finished_8cm / JOURNAL_NAME).records
    assert [r.deterministic_dict() for r in sorted(records, key=lambda r: r.index)] == \
        [r.deterministic_dict() for r in sorted(uninterrupted, key=lambda r: r.index)]
    assert not list(run_dir.rglob("*.tmp"))
    exe = shutil.which("rerun") or str(Path(sys.executable).parent / "rerun")
    verified = subprocess.run([exe, "rrd", "verify", str(run_dir / "run.rrd")],
                              capture_output=True, text=True, timeout=120)
    assert verified.returncode == 0, verified.stderr  # the resumed run's recording is whole
