"""Never write where not asked to, never replace what is not the tool's: through the CLI, as a
user would meet it. An output path that is a device, a FIFO, a directory or a link is refused
in one line (exit 2) and stays what it was; a link inside a run directory (``plots``, the
journal, the recording) is refused, not followed, and what it points to is untouched; the temp
files a killed writer left are removed by the next report or resume. After every refusal each
existing file, inside the run and outside it, has its bytes (or its kind) unchanged."""

from __future__ import annotations

import os
import stat
import subprocess
import sys

import pytest

from raptar_twin.campaign.journal import JOURNAL_NAME, read_journal

from ..cli_helpers import run_cli
from .adversarial import REFUSAL_TIMEOUT_S, copy_run, refused, tree

SCENARIO = "table4_8cm_20deg"  # finished_8cm's


@pytest.fixture
def case(finished_8cm, tmp_path):
    """(a copy of the finished run, an outside directory with a file of its own)."""
    outside = tmp_path / "outside"
    outside.mkdir()
    (outside / "keep.txt").write_bytes(b"not the tool's\n")
    return copy_run(finished_8cm, tmp_path / "run"), outside


def _both(run, outside):
    return tree(run), tree(outside)


def _cli(*args):
    return run_cli(*args, timeout_s=REFUSAL_TIMEOUT_S)


def test_export_over_a_character_device_is_refused_and_it_stays_a_device(case):
    run, outside = case
    device = outside / "null"
    try:
        os.mknod(device, stat.S_IFCHR | 0o666, os.makedev(1, 3))  # /dev/null's numbers
    except PermissionError:
        pytest.skip("mknod needs root")
    before = _both(run, outside)
    refused(_cli("export", run, "--format", "csv", "--out", device), str(device),
            "character device")
    assert _both(run, outside) == before
    assert stat.S_ISCHR(os.lstat(device).st_mode)


@pytest.mark.parametrize("kind", ["directory", "fifo", "link"])
def test_export_over_a_directory_a_fifo_or_a_link_is_refused_naming_it(case, kind):
    run, outside = case
    target = outside / f"out_{kind}"
    if kind == "directory":
        target.mkdir()
    elif kind == "fifo":
        os.mkfifo(target)
    else:
        target.symlink_to(outside / "keep.txt")
    before = _both(run, outside)
    line = refused(_cli("export", run, "--format", "netcdf", "--out", target), str(target))
    assert {"directory": "is a directory", "fifo": "is a FIFO",
            "link": "is a symbolic link"}[kind] in line
    assert ".tmp" not in line  # the path asked for, not a temp file beside it
    assert _both(run, outside) == before


@pytest.mark.parametrize("entry", ["plots", JOURNAL_NAME, "run.nc", "metrics.json"])
def test_report_refuses_a_link_inside_the_run_directory(case, entry):
    """A link to a copy outside: report would write (PNGs, run.nc) or read through it."""
    run, outside = case
    moved = outside / entry
    os.replace(run / entry, moved)
    (run / entry).symlink_to(moved)
    before = _both(run, outside)
    refused(_cli("report", run), str(run / entry), "symbolic link")
    assert _both(run, outside) == before


@pytest.mark.parametrize("entry", [JOURNAL_NAME, "run.rrd", "plots"])
def test_resume_refuses_a_link_inside_the_run_directory(case, entry):
    run, outside = case
    _unfinish(run, 30)
    moved = outside / entry
    os.replace(run / entry, moved)
    (run / entry).symlink_to(moved)
    before = _both(run, outside)
    recording = [] if entry == "run.rrd" else ["--no-rrd"]
    refused(_cli("run", SCENARIO, "--resume", run, *recording), str(run / entry),
            "symbolic link")
    assert _both(run, outside) == before


@pytest.mark.parametrize("entry", ["metrics.json", "frames.json", "plots/figures.json"])
def test_report_refuses_a_fifo_in_the_run_directory_before_reading_it(case, entry):
    run, outside = case
    (run / entry).unlink()
    os.mkfifo(run / entry)
    before = _both(run, outside)
    refused(_cli("report", run), str(run / entry), "is a FIFO")
    assert _both(run, outside) == before


def test_replay_refuses_a_link_inside_the_run_directory(case):
    run, outside = case
    os.replace(run / "plots", outside / "plots")
    (run / "plots").symlink_to(outside / "plots")
    before = _both(run, outside)
    refused(_cli("replay", run), str(run / "plots"), "symbolic link")
    assert _both(run, outside) == before


def test_export_into_a_run_directory_whose_export_folder_is_a_link_is_refused(case):
    run, outside = case
    (run / "export").symlink_to(outside)
    before = _both(run, outside)
    refused(_cli("export", run, "--format", "csv"), str(run / "export"), "symbolic link")
    assert _both(run, outside) == before


def _unfinish(run, keep_lines: int) -> None:
    """The run as a process killed after ``keep_lines`` journal lines left it."""
    journal = run / JOURNAL_NAME
    lines = journal.read_bytes().splitlines(keepends=True)
    journal.write_bytes(b"".join(lines[:keep_lines]))


def _dead_pid() -> int:
    proc = subprocess.run([sys.executable, "-c", "import os; print(os.getpid())"],
                          capture_output=True, text=True, check=True)
    return int(proc.stdout)


@pytest.mark.parametrize("command", ["report", "resume"])
def test_a_killed_writers_temp_files_are_removed_and_a_live_ones_kept(case, command):
    run, _ = case
    dead, live = _dead_pid(), os.getpid()
    stale = [run / f".run.nc.{dead}.0123abcd.tmp", run / "plots" / f".maps.png.{dead}.deadbeef.tmp",
             run / f".journal.jsonl.{dead}.00ff00ff.tmp"]
    kept = run / f".metrics.json.{live}.feedf00d.tmp"
    for path in (*stale, kept):
        path.write_bytes(b"half a file")
    if command == "resume":
        _unfinish(run, 30)
        result = run_cli("run", SCENARIO, "--resume", run, "--no-rrd")
    else:
        result = run_cli("report", run)
    assert result.returncode == 0, result.stderr
    assert not any(p.exists() for p in stale)
    assert kept.read_bytes() == b"half a file"  # its process is alive: its file, not ours
    assert len(read_journal(run / JOURNAL_NAME).records) == 72
