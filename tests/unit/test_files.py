"""The one writer and the one input reader at their edges: targets that are not regular files,
a full disk (a 64 KiB tmpfs; skipped where mounting is not allowed), FIFOs and devices as
inputs, bounds, a killed writer's temp files and foreign entries in a run directory."""

from __future__ import annotations

import os
import stat
import subprocess
import sys
import time

import pytest

from raptar_twin.errors import ScenarioError, StorageError
from raptar_twin.files import (
    refuse_foreign_entries,
    remove_stale_temps,
    write_bytes_atomic,
)
from raptar_twin.input_files import check_input_file, read_input_bytes


@pytest.fixture
def tiny_disk(tmp_path):
    disk = tmp_path / "disk"
    disk.mkdir()
    if os.geteuid() != 0:
        pytest.skip("mounting a tmpfs needs root")
    mounted = subprocess.run(["mount", "-t", "tmpfs", "-o", "size=64k", "tmpfs", str(disk)],
                             capture_output=True)
    if mounted.returncode != 0:
        pytest.skip("mount is not allowed here")
    yield disk
    subprocess.run(["umount", "-l", str(disk)], capture_output=True)


@pytest.mark.parametrize("kind", ["directory", "fifo", "link", "device"])
def test_the_writer_replaces_only_regular_files(tmp_path, kind):
    target = tmp_path / "target"
    if kind == "directory":
        target.mkdir()
    elif kind == "fifo":
        os.mkfifo(target)
    elif kind == "link":
        (tmp_path / "other").write_bytes(b"other's")
        target.symlink_to(tmp_path / "other")
    else:
        try:
            os.mknod(target, stat.S_IFCHR | 0o666, os.makedev(1, 3))
        except PermissionError:
            pytest.skip("mknod needs root")
    mode = os.lstat(target).st_mode
    with pytest.raises(ScenarioError) as exc:
        write_bytes_atomic(target, b"data")
    assert exc.value.file == str(target) and "not a regular file" in exc.value.problem
    assert os.lstat(target).st_mode == mode
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted(
        ["target"] + (["other"] if kind == "link" else []))  # no temp file left
    if kind == "link":
        assert (tmp_path / "other").read_bytes() == b"other's"


def test_a_full_disk_is_a_storage_error_at_once_and_the_old_file_stays(tiny_disk):
    target = tiny_disk / "metrics.json"
    target.write_bytes(b"old")
    t0 = time.monotonic()
    with pytest.raises(StorageError) as exc:
        write_bytes_atomic(target, b"x" * (1 << 20))
    assert time.monotonic() - t0 < 2.0
    assert exc.value.path == str(target) and "No space left on device" in str(exc.value)
    assert target.read_bytes() == b"old"
    assert [p.name for p in tiny_disk.iterdir()] == ["metrics.json"]  # the temp file removed


@pytest.mark.parametrize("kind", ["fifo", "zero", "urandom", "directory"])
def test_an_input_that_is_not_a_regular_file_is_refused_without_blocking(tmp_path, kind):
    path = tmp_path / "input"
    if kind == "fifo":
        os.mkfifo(path)  # no writer: a plain open() would wait forever
    elif kind == "directory":
        path.mkdir()
    else:
        path.symlink_to(f"/dev/{kind}")
    t0 = time.monotonic()
    with pytest.raises(ScenarioError) as exc:
        read_input_bytes(path, 1 << 20, what="mesh file")
    assert time.monotonic() - t0 < 1.0
    assert exc.value.file == str(path) and "not a regular mesh file" in exc.value.problem
    with pytest.raises(ScenarioError, match="not a regular"):
        check_input_file(path)


def test_reads_are_bounded_and_a_head_is_the_first_bytes(tmp_path):
    path = tmp_path / "big"
    path.write_bytes(bytes(range(256)) * 40)  # 10240 bytes
    assert read_input_bytes(path, 10240) == path.read_bytes()
    with pytest.raises(ScenarioError, match="larger than 10239 bytes"):
        read_input_bytes(path, 10239)
    assert read_input_bytes(path, 300, head=True) == path.read_bytes()[:300]


def _dead_pid() -> int:
    out = subprocess.run([sys.executable, "-c", "import os; print(os.getpid())"],
                         capture_output=True, text=True, check=True).stdout
    return int(out)


def test_only_the_temp_files_of_gone_processes_are_removed(tmp_path):
    dead, live = _dead_pid(), os.getpid()
    (tmp_path / "plots").mkdir()
    stale = [tmp_path / f".run.nc.{dead}.0123abcd.tmp",
             tmp_path / "plots" / f".maps.png.{dead}.89abcdef.tmp"]
    kept = [tmp_path / f".meta.json.{live}.0123abcd.tmp", tmp_path / f".x.{dead}.short.tmp",
            tmp_path / "run.nc", tmp_path / f"run.nc.{dead}.0123abcd.tmp"]
    for path in (*stale, *kept):
        path.write_bytes(b"x")
    assert sorted(remove_stale_temps(tmp_path)) == sorted(stale)
    assert all(p.exists() for p in kept) and not any(p.exists() for p in stale)


def test_foreign_entries_below_a_run_directory_are_refused(tmp_path):
    run = tmp_path / "run"
    (run / "plots").mkdir(parents=True)
    (run / "journal.jsonl").write_bytes(b"")
    refuse_foreign_entries(run)
    os.mkfifo(run / "plots" / "figures.json")
    refuse_foreign_entries(run, top_only=True)  # a new run's directory: its own entries only
    with pytest.raises(ScenarioError, match="is a FIFO"):
        refuse_foreign_entries(run)
    (run / "plots" / "figures.json").unlink()
    (run / "run.rrd").symlink_to(tmp_path / "elsewhere.rrd")
    with pytest.raises(ScenarioError, match="symbolic link"):
        refuse_foreign_entries(run, top_only=True)


JOURNAL_SCENARIO = """name = "unit"
[grid]
order = "rows"
[[grid.shells]]
radius_m = 0.05
dphi_deg = 1
theta_deg = [10, 20, 30, 40, 50, 60, 70, 80]
"""


def test_a_journal_append_on_a_full_disk_is_a_storage_error_and_resume_drops_the_torn_line(
        tiny_disk):
    from raptar_twin.campaign.journal import Journal, read_journal
    from raptar_twin.records import PointRecord
    from raptar_twin.scenario.spec import scenario_text_hash

    run = tiny_disk / "run"
    digest = scenario_text_hash(JOURNAL_SCENARIO)
    journal = Journal.create(run, JOURNAL_SCENARIO, digest, {})
    written = 0
    with pytest.raises(StorageError) as exc:
        for index in range(2880):  # far more than 64 KiB of lines
            journal.append(PointRecord(index=index, phi_deg=float(index % 360),
                                       theta_deg=10.0 * (1 + index // 360), radius_m=0.05,
                                       status="measured", power_dbm=-30.0, valid=True,
                                       reason="x" * 200))
            written += 1
    journal.close()
    assert exc.value.path == str(run / "journal.jsonl")
    contents = read_journal(run / "journal.jsonl")  # every whole line reads back
    assert [r.index for r in contents.records] == list(range(written))
    subprocess.run(["mount", "-o", "remount,size=1m", str(tiny_disk)], check=True)
    resumed = Journal.resume(run, digest)
    assert len(resumed.records) == written and resumed.dropped_bytes == \
        (len(contents.torn_tail.encode()) if contents.torn_tail else 0)
    resumed.journal.close()


def test_a_log_file_on_a_full_disk_stops_the_command_in_one_line_not_a_traceback(tiny_disk):
    from ..cli_helpers import run_cli

    fd = os.open(tiny_disk / "filler", os.O_WRONLY | os.O_CREAT)
    with pytest.raises(OSError):
        while True:
            os.write(fd, b"\0" * 4096)
    os.close(fd)
    log_file = tiny_disk / "raptar.log"
    result = run_cli("validate", "table4_8cm_20deg", "--log-file", log_file, "-v", timeout_s=60)
    assert result.returncode == 5, result.stderr
    lines = [line for line in result.stderr.splitlines() if line.strip()]
    assert len(lines) == 1 and "Traceback" not in result.stderr, result.stderr
    assert str(log_file) in lines[0] and "No space left on device" in lines[0]


def test_a_log_file_that_is_a_fifo_nobody_reads_is_refused_at_once(tmp_path):
    from ..cli_helpers import run_cli

    fifo = tmp_path / "log"
    os.mkfifo(fifo)
    result = run_cli("validate", "table4_8cm_20deg", "--log-file", fifo, timeout_s=60)
    assert result.returncode == 2 and "a FIFO nobody reads" in result.stderr, result.stderr
