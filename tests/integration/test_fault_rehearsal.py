"""A lab day rehearsed on the twin: injected reflexes, an analyzer stall, a garbled trace, a DUT
drop-out and a lost link. The scan recovers by itself from all but the lost link, one resume
finishes it, every point is measured exactly once, and the report lists each fault."""

from __future__ import annotations

import json

import pytest

from raptar_twin.campaign.journal import JOURNAL_NAME, read_journal
from raptar_twin.records import check_completeness
from raptar_twin.scenario.loader import load_scenario

from ..cli_helpers import run_cli
from ..conftest import scenario_path

pytestmark = pytest.mark.slow  # two campaign sessions

SCENARIO = "lab_day_rehearsal"
EXIT_FAULT = 3


@pytest.fixture(scope="module")
def rehearsed(tmp_path_factory):
    run_dir = tmp_path_factory.mktemp("rehearsal") / "run"
    first = run_cli("run", SCENARIO, "--out", run_dir, "--no-rrd")
    resumed = run_cli("run", SCENARIO, "--resume", run_dir, "--no-rrd")
    return run_dir, first, resumed


def test_only_the_lost_link_needs_a_resume(rehearsed):
    run_dir, first, resumed = rehearsed
    faults = load_scenario(scenario_path(SCENARIO)).faults
    assert first.returncode == EXIT_FAULT, first.stderr
    lines = first.stderr.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in first.stderr
    assert f"point {faults.lost_link_at[0]}" in lines[0] and "link lost" in lines[0]
    assert f"--resume {run_dir}" in lines[0]
    assert resumed.returncode == 0, resumed.stderr


def test_every_point_exactly_once_and_each_fault_journaled(rehearsed):
    run_dir = rehearsed[0]
    scenario = load_scenario(scenario_path(SCENARIO))
    records = read_journal(run_dir / JOURNAL_NAME).records
    completeness = check_completeness(records, range(scenario.grid.point_count))
    assert completeness.complete, completeness.summary()
    measured = [r.index for r in records if r.status == "measured"]
    assert sorted(measured) == list(range(scenario.grid.point_count))
    faults = {r.index: r.reason for r in records if r.status == "fault"}
    f = scenario.faults
    expected = {**{i: "joint reflex" for i in f.reflex_at},
                f.analyzer_stall_at[0]: "did not answer", f.garbled_trace_at[0]: "malformed trace",
                f.dut_off_at[0]: "no signal", f.lost_link_at[0]: "link lost"}
    assert sorted(faults) == sorted(expected)
    for index, words in expected.items():
        assert words in faults[index], (index, faults[index])
    # each fault once: the retried point was measured on the next attempt
    for index in faults:
        kinds = [r.status for r in records if r.index == index]
        assert kinds == ["fault", "measured"], (index, kinds)


def test_the_recoveries_cost_lab_time(rehearsed):
    run_dir = rehearsed[0]
    scenario = load_scenario(scenario_path(SCENARIO))
    records = read_journal(run_dir / JOURNAL_NAME).records
    by_index = {}
    for r in records:
        by_index.setdefault(r.index, []).append(r)
    reflex = scenario.faults.reflex_at[0]
    fault, measured = by_index[reflex]
    assert measured.lab_time_s - fault.lab_time_s >= scenario.faults.reflex_recovery_s \
        + scenario.acquisition.dwell_s
    dut = scenario.faults.dut_off_at[0]
    fault, measured = by_index[dut]
    assert measured.lab_time_s - fault.lab_time_s >= scenario.recovery.reacquire_wait_s


def test_the_report_lists_each_fault(rehearsed):
    run_dir = rehearsed[0]
    report = (run_dir / "report.md").read_text()
    section = report.split("## Faults", 1)[1].split("\n## ", 1)[0]
    records = read_journal(run_dir / JOURNAL_NAME).records
    faults = [r for r in records if r.status == "fault"]
    assert f"{len(faults)} faults at {len(faults)} points" in section
    for r in faults:
        assert f"| {r.index} |" in section
    assert "complete: all 72 points measured once and valid" in report
    metrics = json.loads((run_dir / "metrics.json").read_text())
    assert load_scenario(scenario_path(SCENARIO)).expect.violations(metrics) == []


def test_injected_faults_are_refused_with_real_hardware(tmp_path):
    result = run_cli("run", SCENARIO, "--out", tmp_path / "run", "--robot",
                     "franka://192.0.2.1")
    assert result.returncode == 2, result.stderr
    assert "faults: injected robot faults need the twin robot" in result.stderr
    assert not (tmp_path / "run").exists()
