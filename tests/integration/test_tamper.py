"""A hand-edited journal is refused where users meet it (report, compare, run --resume): one line
naming the file, the line and the field, before anything is written. Blank lines, a resumed
run's fault record and its retry, a torn last line and a run from before the checksums are not
tampering and are accepted."""

from __future__ import annotations

import dataclasses
import json
import re
import shutil
from collections.abc import Callable

import pytest

from raptar_twin.records import PointRecord
from raptar_twin.scenario.grid import scan_points
from raptar_twin.scenario.loader import load_scenario

from ..cli_helpers import run_cli
from .test_refusals import _refused, _snapshot

SCENARIO = "table4_8cm_20deg"  # 72 points, 4 rings of 18
EDITED = 29  # the index on line 30, mid-journal (second ring, serpentine)


@pytest.fixture
def finished(finished_8cm):
    """A finished run of SCENARIO, with run.rrd (shared: copy it before changing anything)."""
    return finished_8cm


@pytest.fixture
def clean(finished, tmp_path):
    copy = tmp_path / "clean"
    shutil.copytree(finished, copy)
    return copy


@pytest.fixture
def run_copy(finished, tmp_path):
    copy = tmp_path / "run"
    shutil.copytree(finished, copy)
    return copy


def _mae_and_count(compared) -> tuple[float, int]:
    out = json.loads(compared.stdout.splitlines()[-1])
    return out["mae_db"], out["points_compared"]


def _lines(run_dir) -> list[bytes]:
    return (run_dir / "journal.jsonl").read_bytes().splitlines(keepends=True)


def _rewrite(run_dir, edit: Callable[[list[bytes]], None]) -> None:
    lines = _lines(run_dir)
    edit(lines)
    (run_dir / "journal.jsonl").write_bytes(b"".join(lines))


def _power_digit(lines: list[bytes]) -> None:
    lines[EDITED] = re.sub(rb'("power_dbm":-?\d+\.\d*?)(\d)(,)',
                           lambda m: m[1] + str((int(m[2]) + 1) % 10).encode() + m[3],
                           lines[EDITED], count=1)


def _phi(lines: list[bytes]) -> None:
    phi = json.loads(lines[EDITED])["phi_deg"]
    lines[EDITED] = lines[EDITED].replace(f'"phi_deg":{phi!r}'.encode(),
                                          f'"phi_deg":{phi + 5.0!r}'.encode())


def _duplicated_line(lines: list[bytes]) -> None:
    lines.insert(40, lines[9])  # index 9 again as line 41


def _rehashed(index: int | None = None, phi_step_deg: float = 0.0) -> Callable[[list[bytes]],
                                                                                None]:
    """An edit whose checksum was recomputed: only the grid check can tell."""
    def edit(lines: list[bytes]) -> None:
        record = PointRecord.from_json(lines[EDITED].decode())
        forged = dataclasses.replace(record, phi_deg=record.phi_deg + phi_step_deg,
                                     index=record.index if index is None else index)
        lines[EDITED] = (forged.to_json() + "\n").encode()
    return edit


@pytest.mark.parametrize("edit, field, words", [
    (_power_digit, "line 30.sha256", "does not match the record's content"),
    (_phi, "line 30.phi_deg", "is not grid point 29's phi_deg"),
    (_duplicated_line, "line 41.index", "point 9 was already settled (line 10)"),
    (_rehashed(phi_step_deg=5.0), "line 30.phi_deg", "is not grid point 29's phi_deg"),
    (_rehashed(index=99), "line 30.index", "99 is not a point of the run's grid"),
], ids=["power_digit", "phi", "duplicated_line", "rehashed_phi", "rehashed_index"])
def test_an_edited_journal_is_refused_by_report_compare_and_resume(clean, run_copy, edit, field,
                                                                   words):
    _rewrite(run_copy, edit)
    assert _lines(run_copy) != _lines(clean)
    prefix = f"error: {run_copy / 'journal.jsonl'}: {field}: "
    before, clean_before = _snapshot(run_copy), _snapshot(clean)
    _refused(run_cli("report", run_copy), prefix, words)
    _refused(run_cli("compare", clean, run_copy, "--json"), prefix, words)
    _refused(run_cli("compare", run_copy, clean), prefix, words)
    _refused(run_cli("run", SCENARIO, "--resume", run_copy), prefix, words)
    assert _snapshot(run_copy) == before  # run.rrd included
    assert _snapshot(clean) == clean_before


def test_blank_lines_anywhere_are_accepted(clean, run_copy):
    def blanks(lines: list[bytes]) -> None:
        lines[60:60] = [b"\n", b"  \n"]
        lines[20:20] = [b"\n"]
        lines.insert(0, b"\n")
        lines.append(b"\n")
    _rewrite(run_copy, blanks)
    compared = run_cli("compare", clean, run_copy, "--json")
    assert compared.returncode == 0, compared.stderr
    assert _mae_and_count(compared) == (0.0, 72)
    resumed = run_cli("run", SCENARIO, "--resume", run_copy, "--no-rrd", "--json")
    assert resumed.returncode == 0, resumed.stderr
    assert json.loads(resumed.stdout.splitlines()[-1])["measured"] == 72
    assert "torn" not in resumed.stderr
    assert [line for line in _lines(run_copy) if line.strip()] == _lines(clean)


def test_a_resumed_run_with_a_fault_record_then_its_retry_is_accepted(clean, run_copy):
    point = scan_points(load_scenario(SCENARIO).grid)[40]

    def stopped_at_40(lines: list[bytes]) -> None:  # what a run that stopped there leaves
        del lines[40:]
        fault = PointRecord(index=40, phi_deg=point.phi_deg, theta_deg=point.theta_deg,
                            radius_m=point.radius_m, status="fault",
                            reason="point 40: analyzer timeout",
                            lab_time_s=json.loads(lines[-1])["lab_time_s"] + 12.0,
                            wall_time_utc="2026-12-17T10:00:00.000+00:00")
        lines.append((fault.to_json() + "\n").encode())
    _rewrite(run_copy, stopped_at_40)
    resumed = run_cli("run", SCENARIO, "--resume", run_copy, "--no-rrd", "--json")
    assert resumed.returncode == 0, resumed.stderr
    assert json.loads(resumed.stdout.splitlines()[-1])["measured"] == 72
    records = [json.loads(line) for line in _lines(run_copy)]
    assert [r["index"] for r in records] == [*range(41), *range(40, 72)]
    assert records[40]["status"] == "fault" and records[41]["status"] == "measured"
    report = run_cli("report", run_copy)
    assert report.returncode == 0, report.stderr
    assert json.loads((run_copy / "metrics.json").read_text())["completeness"]["complete"]
    compared = run_cli("compare", clean, run_copy, "--json")
    assert compared.returncode == 0, compared.stderr
    assert _mae_and_count(compared)[1] == 72


def test_a_torn_last_line_is_still_dropped_on_resume(clean, run_copy):
    whole = (run_copy / "journal.jsonl").read_bytes()
    (run_copy / "journal.jsonl").write_bytes(whole + _lines(run_copy)[5][:57])
    resumed = run_cli("run", SCENARIO, "--resume", run_copy, "--no-rrd")
    assert resumed.returncode == 0, resumed.stderr
    assert "dropped a torn last line (57 bytes)" in resumed.stderr + resumed.stdout
    assert (run_copy / "journal.jsonl").read_bytes() == whole


def test_a_run_from_before_the_checksums_is_read_but_not_resumed(clean, run_copy):
    def without_checksums(lines: list[bytes]) -> None:
        for i, line in enumerate(lines):
            lines[i] = re.sub(rb',"sha256":"[0-9a-f]{16}"\}', b"}", line)
    _rewrite(run_copy, without_checksums)
    assert b"sha256" not in (run_copy / "journal.jsonl").read_bytes()
    prefix = f"error: {run_copy / 'journal.jsonl'}: line 1.sha256: missing"
    _refused(run_cli("compare", clean, run_copy), prefix)  # version 2 says they are there
    meta = json.loads((run_copy / "meta.json").read_text())
    (run_copy / "meta.json").write_text(json.dumps({**meta, "journal_schema_version": 1}))
    compared = run_cli("compare", clean, run_copy, "--json")
    assert compared.returncode == 0, compared.stderr
    assert _mae_and_count(compared) == (0.0, 72)
    before = _snapshot(run_copy)
    _refused(run_cli("run", SCENARIO, "--resume", run_copy),
             f"error: {run_copy / 'meta.json'}: journal_schema_version: is 1, this version "
             "appends only to version 2 journals")
    assert _snapshot(run_copy) == before
    report = run_cli("report", run_copy)
    assert report.returncode == 0, report.stderr
