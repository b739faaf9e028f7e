"""A lab day rehearsed on the twin: injected reflexes, an analyzer stall, a garbled trace, a
silent DUT, a DUT that reads 20 dB low, a slow DUT drift and a lost link. The scan recovers by
itself from all but the lost link, one resume finishes it, every point ends measured and valid,
the low reading is retaken (the twin's prediction tells it from data), the drifted stretch is
re-queued by the tie point and measured again, and the report lists each fault and draws the
tie point's drift."""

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
    path = scenario_path(SCENARIO)
    first = run_cli("run", path, "--out", run_dir, "--no-rrd")
    resumed = run_cli("run", path, "--resume", run_dir, "--no-rrd")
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


def test_every_point_ends_measured_and_each_fault_journaled(rehearsed):
    run_dir = rehearsed[0]
    scenario = load_scenario(scenario_path(SCENARIO))
    contents = read_journal(run_dir / JOURNAL_NAME)
    records = contents.records
    completeness = check_completeness(records, range(scenario.grid.point_count))
    assert completeness.complete, completeness.summary()
    requeued = {i for t in contents.ties for i, _ in t.requeued}
    faults = {r.index: r.reason for r in records
              if r.status == "fault" and not r.reason.startswith("re-queued by tie")}
    f = scenario.faults
    expected = {**{i: "joint reflex" for i in f.reflex_at},
                f.analyzer_stall_at[0]: "did not answer", f.garbled_trace_at[0]: "malformed trace",
                f.dut_off_at[0]: "no signal", f.dut_drop_at[0]: "below the twin's prediction",
                f.lost_link_at[0]: "link lost"}
    assert sorted(faults) == sorted(expected)
    for index, words in expected.items():
        assert words in faults[index], (index, faults[index])
    # each fault once: the retried point was measured on the next attempt; a point the tie
    # re-queued was measured once more after it
    for index in range(scenario.grid.point_count):
        kinds = [r.status for r in records if r.index == index]
        want = (["fault", "measured"] if index in faults else ["measured"])
        if index in requeued:
            want += ["fault", "measured"]
        assert kinds == want, (index, kinds)


def test_the_drop_out_is_retaken_and_the_drifted_stretch_requeued(rehearsed):
    run_dir = rehearsed[0]
    f = load_scenario(scenario_path(SCENARIO)).faults
    contents = read_journal(run_dir / JOURNAL_NAME)
    drop = f.dut_drop_at[0]
    low, retaken = [r for r in contents.records if r.index == drop]
    assert "implausible" in low.reason and retaken.valid
    neighbours = [r.power_dbm for r in contents.records if r.index in (drop - 1, drop + 1)]
    assert abs(retaken.power_dbm - sum(neighbours) / 2) < 3.0, (retaken, neighbours)
    bad = [t for t in contents.ties if not t.good]
    assert len(bad) == 1 and bad[0].drift_db < -1.0, contents.ties
    first, end = f.dut_drift_points
    # the tie after the drift began re-queued every point since the good tie before it: the
    # whole drifted stretch, and nothing the tie before had vouched for
    stretch = {i for i, _ in bad[0].requeued}
    assert set(range(first, end)) <= stretch
    good_before = max(t.records_before for t in contents.ties if t.number < bad[0].number)
    assert min(stretch) == contents.records[good_before].index
    assert all(t.good for t in contents.ties if t.number > bad[0].number)
    # measured again once the drift was over: within the noise of the first, undrifted readings
    by_index = {}
    for r in contents.records:
        if r.status == "measured":
            by_index.setdefault(r.index, []).append(r.power_dbm)
    drifted = [by_index[i][0] - by_index[i][1] for i in range(first, end)]
    assert min(drifted) < -1.0, drifted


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
    contents = read_journal(run_dir / JOURNAL_NAME)
    faults = [r for r in contents.records if r.status == "fault"]
    points = {r.index for r in faults}
    assert f"{len(faults)} faults at {len(points)} points" in section
    for r in faults:
        assert f"| {r.index} |" in section
    ties = report.split("## Tie point", 1)[1].split("\n## ", 1)[0]
    assert f"{len(contents.ties)} readings of the tie point" in ties and "1 bad" in ties
    assert "tie_drift.png" in report and (run_dir / "plots" / "tie_drift.png").exists()
    assert "complete: all 72 points measured once and valid" in report
    metrics = json.loads((run_dir / "metrics.json").read_text())
    assert load_scenario(scenario_path(SCENARIO)).expect.violations(metrics) == []


def test_injected_faults_are_refused_with_real_hardware(tmp_path):
    result = run_cli("run", SCENARIO, "--out", tmp_path / "run", "--robot",
                     "franka://192.0.2.1")
    assert result.returncode == 2, result.stderr
    assert "faults: injected robot faults need the twin robot" in result.stderr
    assert not (tmp_path / "run").exists()
