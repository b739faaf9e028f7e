"""`status` a user can trust: polled from another process through the whole end of a run it never
calls the live run killed, and what is not a run directory is refused, not shown as a run."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import threading
import time

import pytest

from raptar_twin.campaign.journal import Journal
from raptar_twin.campaign.status import run_status
from raptar_twin.errors import ScenarioError
from raptar_twin.run_layout import RunLayout
from raptar_twin.scenario.spec import scenario_text_hash

from ..cli_helpers import run_cli, small_scenario

# 252 points: the scan and the report (run.nc, metrics, figures: several seconds) both last long
# enough for many polls, the recording (run.rrd) closes between them.
WATCHED, WATCHED_POINTS = "table4_5cm_10deg", 252


def _status(run_dir) -> tuple[int, dict | None, str]:
    shown = run_cli("status", run_dir, "--json", timeout_s=120)
    seen = json.loads(shown.stdout.strip().splitlines()[-1]) if shown.returncode == 0 else None
    return shown.returncode, seen, shown.stderr


class _DensePoller(threading.Thread):
    """run_status in a tight loop from this process (the run is another one), for the short
    spans between the CLI's polls (each a whole interpreter start)."""

    def __init__(self, run_dir) -> None:
        super().__init__(daemon=True)
        self.run_dir, self.seen, self.errors = run_dir, [], []
        self.done = threading.Event()

    def run(self) -> None:
        while not self.done.is_set():
            if (self.run_dir / RunLayout.META).exists():
                try:
                    self.seen.append(run_status(self.run_dir).to_json_dict())
                except ScenarioError as exc:  # e.g. a torn read would be a defect as well
                    self.errors.append(str(exc))
            time.sleep(0.002)


def _consistent(seen: dict) -> bool:
    """A run is held by its process, or nobody holds it and it is done: never a live run shown
    killed or stopped."""
    return seen["exit_status"] != "killed" and (
        seen["running"] or (seen["finished"] and seen["exit_status"] == "finished"))


@pytest.mark.slow
def test_status_polled_through_the_end_of_a_run_never_calls_it_killed(tmp_path):
    run_dir = tmp_path / "run"
    proc = subprocess.Popen([sys.executable, "-m", "raptar_twin", "run", WATCHED, "--out",
                             str(run_dir)], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True)
    dense = _DensePoller(run_dir)
    dense.start()
    polls = []
    deadline = time.monotonic() + 600.0
    try:
        while time.monotonic() < deadline:
            exited = proc.poll() is not None
            if (run_dir / RunLayout.META).exists():
                code, seen, stderr = _status(run_dir)
                assert code == 0, stderr
                polls.append(seen)
            if exited:
                break
            time.sleep(0.02)
    finally:
        out, err = proc.communicate(timeout=600)
        dense.done.set()
        dense.join(timeout=60)
    assert proc.returncode == 0, err
    assert not dense.errors, dense.errors[:3]
    bad = [s for s in polls + dense.seen if not _consistent(s)]
    assert not bad, [(s["settled"], s["running"], s["finished"], s["exit_status"])
                     for s in bad[:5]]
    every = polls + dense.seen
    scanning = [s for s in every if s["running"] and s["exit_status"] == "running"]
    writing = [s for s in every if s["running"] and s["exit_status"] == "finished"]
    assert scanning and writing and len(dense.seen) > 100, (len(polls), len(dense.seen))
    assert all(s["settled"] == WATCHED_POINTS for s in writing)
    final = polls[-1]
    assert not final["running"] and final["finished"]
    assert (final["exit_status"], final["exit_code"]) == ("finished", 0)
    assert out.strip().splitlines()[-1] == f"report: {RunLayout(run_dir).report}"
    shown = run_cli("status", run_dir)
    assert shown.returncode == 0 and ": finished\n" in shown.stdout


def _a_run(tmp_path):
    """A run directory as a run makes it (scenario copy, meta.json, journal)."""
    text = small_scenario("status_probe")
    run_dir = tmp_path / "run"
    Journal.create(run_dir, text, scenario_text_hash(text), {"scenario": "status_probe",
                                                             "points": 4}).close()
    return run_dir


def _refused(run_dir, *expected: str) -> None:
    before = {p: p.read_bytes() for p in run_dir.rglob("*") if p.is_file()} \
        if run_dir.is_dir() else {}
    for extra in ((), ("--json",)):
        shown = run_cli("status", run_dir, *extra)
        assert shown.returncode == 2, shown.stdout
        assert shown.stderr.count("\n") == 1 and shown.stderr.startswith("error: "), shown.stderr
        assert "Traceback" not in shown.stderr and shown.stdout == ""
        for text in expected:
            assert text in shown.stderr, shown.stderr
    assert {p: p.read_bytes() for p in before} == before


def test_status_of_a_fresh_run_directory_is_a_run(tmp_path):
    shown = run_cli("status", _a_run(tmp_path), "--json")
    assert shown.returncode == 0, shown.stderr
    seen = json.loads(shown.stdout.strip().splitlines()[-1])
    assert (seen["scenario"], seen["points"], seen["settled"], seen["running"]) == \
        ("status_probe", 4, 0, False)


@pytest.mark.parametrize("meta,field", [
    ({"name": "someone else's project", "version": 3}, "scenario_hash"),
    ({"scenario_hash": "ab" * 32}, "journal_schema_version"),
    ({"scenario_hash": "ab" * 32, "journal_schema_version": 2, "points": "many"}, "points"),
    ({"scenario_hash": "ab" * 32, "journal_schema_version": 2, "sessions": {"a": 1}},
     "sessions"),
    ({"scenario_hash": "ab" * 32, "journal_schema_version": 2, "sessions": ["x"]}, "sessions"),
    ([1, 2, 3], "expected a JSON object"),
])
def test_status_refuses_a_meta_json_that_is_not_a_runs(tmp_path, meta, field):
    run_dir = tmp_path / "foreign"
    run_dir.mkdir()
    (run_dir / RunLayout.SCENARIO).write_text(small_scenario("x"))
    (run_dir / RunLayout.META).write_text(json.dumps(meta))
    _refused(run_dir, "meta.json", field)


def test_status_refuses_a_run_directory_without_its_scenario_copy(tmp_path):
    run_dir = _a_run(tmp_path)
    (run_dir / RunLayout.SCENARIO).unlink()
    _refused(run_dir, "scenario.toml", "missing; not a raptar-twin run directory")


def test_status_refuses_a_journal_that_is_a_symlink_loop_a_link_or_a_fifo(tmp_path):
    run_dir = _a_run(tmp_path)
    journal = run_dir / RunLayout.JOURNAL
    journal.unlink()
    journal.symlink_to(journal.name)  # a link to itself: ELOOP on every open
    _refused(run_dir, "journal.jsonl", "symbolic link")
    journal.unlink()
    outside = tmp_path / "elsewhere.jsonl"
    outside.write_text("")
    journal.symlink_to(outside)
    _refused(run_dir, "journal.jsonl", "symbolic link")
    journal.unlink()
    os.mkfifo(journal)
    _refused(run_dir, "journal.jsonl", "not a regular file")  # and returns: never opened
