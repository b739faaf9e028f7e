"""DUT health through real (short) campaigns on the twin, each ``[health]`` limit at its boundary:

* ``retakes``: a DUT that reads 20 dB low for three readings (10 s apart, for 25 s) is retaken
  exactly min(N, 3) times, each a fault naming the twin's prediction, then measured (N >= 3) or
  journaled invalid (N = 2); a silent DUT without ``min_snr_db`` is caught the same way.
* ``tie_every_points``: ties at the start, after every N settled measurements and at the end,
  at the journal positions a brute-force count gives, for N below, at and above the grid size.
* ``tie_requeues_max``: a DUT that keeps drifting makes exactly M bad ties in a row, each
  re-queueing what it cannot vouch for, then the scan stops (exit 3) with the resume command;
  the resume (the drift gone) measures the re-queued points again and completes.
"""

from __future__ import annotations

import json
from itertools import pairwise

import pytest

from raptar_twin.campaign.journal import read_journal
from raptar_twin.exit_codes import EXIT_OK
from raptar_twin.records import check_completeness

from ..cli_helpers import run_cli

pytestmark = pytest.mark.slow
EXIT_FAULT = 3
WAIT_S = 10.0
LOW_READINGS = 3  # readings that start while the DUT reads low: at ~0, ~10 and ~20 s of 25 s


def scenario(name: str, points: int, extra: str) -> str:
    return f"""
name = "{name}"
[grid]
[[grid.shells]]
radius_m = 0.08
dphi_deg = {360 // points}
theta_deg = [20]
[robot]
scaling = 0.5
[acquisition]
dwell_s = 0.05
{extra}
"""


def run(tmp_path, text: str, *more: str):
    path = tmp_path / "health.toml"
    path.write_text(text)
    run_dir = tmp_path / "run"
    return path, run_dir, run_cli("run", path, "--out", run_dir, "--no-rrd", *more)


def lines(run_dir) -> list[dict]:
    return [json.loads(line) for line in (run_dir / "journal.jsonl").read_text().splitlines()]


@pytest.mark.parametrize("retakes", [LOW_READINGS - 1, LOW_READINGS, LOW_READINGS + 1])
def test_an_implausible_reading_is_retaken_exactly_as_often_as_allowed(tmp_path, retakes):
    text = scenario("retakes", 3, f"""[faults]
dut_drop_at = [1]
dut_drop_db = 20.0
dut_drop_s = 25.0
[health]
retakes = {retakes}
retake_wait_s = {WAIT_S}
""")
    _, run_dir, result = run(tmp_path, text)
    assert result.returncode == EXIT_OK, result.stderr
    at_point = [r for r in lines(run_dir) if r.get("index") == 1]
    caught = min(retakes, LOW_READINGS)
    assert [r["status"] for r in at_point[:-1]] == ["fault"] * caught, at_point
    for r in at_point[:-1]:
        assert r["reason"].startswith("implausible: ") and "below the twin's prediction" in \
            r["reason"] and r["reason"].endswith(f"acquiring again in {WAIT_S:g} s"), r
    last = at_point[-1]
    if retakes < LOW_READINGS:
        assert last["status"] == "invalid" and last["reason"].startswith("implausible: "), last
    else:
        assert last["status"] == "measured", last
        others = [r["power_dbm"] for r in lines(run_dir) if r.get("index") in (0, 2)]
        assert last["power_dbm"] > min(others) - 10.0  # the DUT's own level, not 20 dB low
    times = [r["lab_time_s"] for r in at_point]
    assert all(b - a >= WAIT_S for a, b in pairwise(times)), times


def test_a_silent_dut_is_never_data(tmp_path):
    """The DUT off at point 0, no ``min_snr_db``: the noise floor is not journaled as valid."""
    text = scenario("silent", 3, """[faults]
dut_off_at = [0]
dut_off_s = 25.0
[health]
retake_wait_s = 30.0
""")
    _, run_dir, result = run(tmp_path, text)
    assert result.returncode == EXIT_OK, result.stderr
    at_point = [r for r in lines(run_dir) if r.get("index") == 0]
    assert [r["status"] for r in at_point] == ["fault", "measured"], at_point
    assert "implausible" in at_point[0]["reason"]
    neighbours = [r["power_dbm"] for r in lines(run_dir) if r.get("index") in (1, 2)]
    assert abs(at_point[1]["power_dbm"] - max(neighbours)) < 15.0


def tie_positions(points: int, every: int) -> list[int]:
    """Brute force: walk the scan, a tie before the first point, after every ``every``-th
    settled one, and at the end unless one was just taken."""
    out, since = [0], 0
    for done in range(1, points + 1):
        since += 1
        if since == every:
            out.append(done)
            since = 0
    if since:
        out.append(points)
    return out


@pytest.mark.parametrize("every", [2, 5, 6, 7])
def test_ties_come_first_after_every_n_measurements_and_at_the_end(tmp_path, every):
    text = scenario("ties", 6, f"[health]\ntie_every_points = {every}\n")
    _, run_dir, result = run(tmp_path, text)
    assert result.returncode == EXIT_OK, result.stderr
    contents = read_journal(run_dir / "journal.jsonl")
    assert [t.records_before for t in contents.ties] == tie_positions(6, every)
    assert all(t.good for t in contents.ties), contents.ties
    assert contents.ties[0].drift_db is None  # the reference
    assert all(abs(t.drift_db) <= 1.0 for t in contents.ties[1:])
    assert check_completeness(contents.records, range(6)).complete
    report = (run_dir / "report.md").read_text()
    assert f"{len(contents.ties)} readings of the tie point" in report
    assert (run_dir / "plots" / "tie_drift.png").stat().st_size > 10_000


def since_last_good(contents, bad) -> tuple:
    """Brute force: the measurements whose reading settled between the last good tie before
    ``bad`` and ``bad`` itself, and stood (not re-queued) when ``bad`` was taken."""
    last_good = max(t.records_before for t in contents.ties if t.good and t.number < bad.number)
    before = contents.records[:bad.records_before]
    out = []
    for n, r in enumerate(before):
        later = [x for x in before[n + 1:] if x.scan_key == r.scan_key]
        if n >= last_good and r.status in ("measured", "invalid") and not later:
            out.append(r.scan_key)
    return tuple(out)


@pytest.mark.parametrize("requeues_max", [1, 2])
def test_a_dut_that_keeps_drifting_stops_the_scan_after_m_bad_ties_and_a_resume_finishes(
        tmp_path, requeues_max):
    text = scenario("drifting", 4, f"""[faults]
dut_drift_points = [1, 4]
dut_drift_db_per_s = -0.5
[health]
tie_every_points = 2
tie_requeues_max = {requeues_max}
""")
    path, run_dir, first = run(tmp_path, text)
    assert first.returncode == EXIT_FAULT, first.stderr
    assert first.stderr.count("\n") == 1 and "Traceback" not in first.stderr
    assert f"tie point: {requeues_max} bad ties in a row" in first.stderr
    assert f"--resume {run_dir}" in first.stderr
    stopped = read_journal(run_dir / "journal.jsonl")
    bad = [t for t in stopped.ties if not t.good]
    assert len(bad) == requeues_max and stopped.ties[-1] is bad[-1]
    assert all(t.drift_db < -1.0 and t.requeued for t in bad), bad
    for t in bad:
        assert t.requeued == since_last_good(stopped, t), t
    resumed = run_cli("run", path, "--resume", run_dir, "--no-rrd")
    assert resumed.returncode == EXIT_OK, resumed.stderr
    contents = read_journal(run_dir / "journal.jsonl")
    assert check_completeness(contents.records, range(4)).complete
    assert contents.ties[-1].good
    for t in bad:  # every re-queued measurement was taken again after its bad tie
        for index, _ in t.requeued:
            after = [r for r in contents.records[t.records_before:] if r.index == index]
            assert after[0].status == "fault" and after[-1].status == "measured", after
