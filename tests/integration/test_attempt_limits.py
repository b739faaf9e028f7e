"""``[recovery] point_attempts`` is how hard a lab day tries before it stops: exactly N attempts.

Each run scans three points with ``point_attempts = N``. Point 0 meets N - 1 recoverable faults
and must be measured on its N-th attempt; point 1 meets N and the scan must stop there, with the
journal intact, exit 3 and the one-line message that names the resume command; point 2 is never
attempted. Faults fire once per run on the first attempt at their point, so several faults at one
point are several kinds, each met by a different attempt: the reflex in the motion, then the
analyzer's stall (its next reply), then the garbled trace (its next trace answer).
"""

from __future__ import annotations

import json

import pytest

from raptar_twin.exit_codes import EXIT_FAULT, EXIT_OK

from ..cli_helpers import run_cli, small_scenario

#: The recoverable fault kinds, the first ``count`` of them put at a point that gets ``count``.
FAULT_KINDS = ("reflex_at", "garbled_trace_at", "analyzer_stall_at")
#: The words each fault's journal record carries.
FAULT_WORDS = {"reflex_at": "joint reflex", "analyzer_stall_at": "did not answer",
               "garbled_trace_at": "malformed trace"}


def attempts_scenario(attempts: int) -> str:
    """Three points; point 0 gets ``attempts - 1`` faults, point 1 gets ``attempts``."""
    at = {kind: [p for p, count in ((0, attempts - 1), (1, attempts)) if i < count]
          for i, kind in enumerate(FAULT_KINDS)}
    faults = "\n".join(f"{kind} = {json.dumps(points)}" for kind, points in at.items())
    return small_scenario(f"attempts_{attempts}", dphi_deg=120, tail=f"""\
# a stall beyond the timeout is an instrument fault (wall time: keep both short)
timeout_s = 1.0
[faults]
{faults}
reflex_recovery_s = 0.5
analyzer_stall_s = 1.5
[recovery]
point_attempts = {attempts}
""")


def journal(run_dir) -> list[dict]:
    return [json.loads(line) for line in (run_dir / "journal.jsonl").read_text().splitlines()]


@pytest.fixture(scope="module", params=[1, 2, 3], ids=lambda n: f"point_attempts={n}")
def stopped_run(request, tmp_path_factory):
    attempts = request.param
    root = tmp_path_factory.mktemp(f"attempts{attempts}")
    path = root / "attempts.toml"
    path.write_text(attempts_scenario(attempts))
    run_dir = root / "run"
    result = run_cli("run", path, "--out", run_dir, "--no-rrd")
    return attempts, path, run_dir, result


def test_a_point_is_measured_on_its_last_allowed_attempt(stopped_run):
    attempts, _, run_dir, _ = stopped_run
    kinds = [r["status"] for r in journal(run_dir) if r["index"] == 0]
    assert kinds == ["fault"] * (attempts - 1) + ["measured"], kinds
    reasons = [r["reason"] for r in journal(run_dir) if r["index"] == 0 and r["status"] == "fault"]
    for kind in FAULT_KINDS[:attempts - 1]:  # each injected fault met by its own attempt
        assert sum(FAULT_WORDS[kind] in reason for reason in reasons) == 1, (kind, reasons)


def test_one_fault_more_stops_the_scan_with_the_journal_intact(stopped_run):
    attempts, path, run_dir, result = stopped_run
    assert result.returncode == EXIT_FAULT, result.stderr
    records = journal(run_dir)
    at_one = [r["status"] for r in records if r["index"] == 1]
    assert at_one == ["fault"] * attempts, at_one
    assert not [r for r in records if r["index"] == 2]  # stopped there: nothing after it
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in result.stderr, result.stderr
    last_fault = [r["reason"] for r in records if r["index"] == 1][-1]
    assert lines[0].startswith("error: ") and f"{last_fault}; " in lines[0], (last_fault, lines)
    assert lines[0].endswith(f"the journal is intact: resume the run in {run_dir} "
                             f"(raptar-twin run {path} --resume {run_dir})"), lines[0]


def test_the_stopped_run_resumes_to_every_point_measured_once(stopped_run):
    attempts, path, run_dir, _ = stopped_run
    if attempts != 2:
        pytest.skip("one resume covers the stop; the others only count attempts")
    resumed = run_cli("run", path, "--resume", run_dir, "--no-rrd")
    assert resumed.returncode == EXIT_OK, resumed.stderr
    measured = [r["index"] for r in journal(run_dir) if r["status"] == "measured"]
    assert sorted(measured) == [0, 1, 2]
    # the faults fired once: the resumed point is measured on its first attempt after resume
    assert [r["status"] for r in journal(run_dir) if r["index"] == 1] == \
        ["fault"] * attempts + ["measured"]
