"""The ``[health]`` defaults against the shipped scenarios: no false alarm over noise seeds 0-9,
and a silent DUT caught.

Default suite: the seed-0 8 cm journal (the fixture a run of the shipped scenario made) judged
reading by reading: every reading plausible, and comfortably so (the largest shortfall below the
twin's prediction is under half the threshold), while the same readings 20 dB low are each
implausible wherever the prediction stands clear of the noise floor.

``extended`` (about 15 minutes of wall time per seed): every shipped scenario, its injected
faults removed and a tie point every 12 measurements, run on seeds 0-9: no reading is judged
implausible and no tie is bad; and on seed 0 a DUT silent at the scenario's strongest point is
never journaled as a valid reading there.
"""

from __future__ import annotations

import json
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

import raptar_twin as rt
from raptar_twin.campaign.health import PlausibilityCheck
from raptar_twin.campaign.journal import read_journal
from raptar_twin.records import PointRecord
from raptar_twin.scenario.faults_spec import FaultSpec

from ..conftest import scenario_path, shipped_scenarios

FIXTURE = Path(__file__).resolve().parents[1] / "fixtures" / "journal_table4_8cm_seed0.jsonl"
DROP_DB = 20.0


def _fixture_records() -> list[PointRecord]:
    return [PointRecord.from_json(line) for line in FIXTURE.read_text().splitlines()]


def test_the_seed0_readings_are_plausible_and_each_20_db_drop_is_not():
    check = PlausibilityCheck(rt.load_scenario(scenario_path("table4_8cm_20deg")))
    records = _fixture_records()
    predictions = [check.predict(r.q_rad, r.dwell_s) for r in records]
    below = np.array([p.expected_dbm - r.power_dbm for p, r in zip(predictions, records)])
    thresholds = np.array([p.threshold_db for p in predictions])
    assert np.all(below < thresholds / 2), (below.max(), thresholds.min())
    assert all(check.problem(r.polarization, r.q_rad, r.dwell_s, r.power_dbm) is None
               for r in records)
    # the DUT 20 dB low: caught at every point whose drop stays above the noise floor's reading
    floor = max(r.noise_floor_dbm for r in records)
    clear = [(p, r) for p, r in zip(predictions, records) if p.expected_dbm - DROP_DB > floor + 3]
    assert len(clear) > len(records) // 2
    assert all(p.problem(r.power_dbm - DROP_DB) is not None for p, r in clear)


def _clean(path: Path, **health):
    scenario = rt.load_scenario(path)
    return replace(scenario, faults=FaultSpec(),
                   health=replace(scenario.health, **({"tie_every_points": 12} | health)))


def _alarms(run_dir: Path) -> list[str]:
    contents = read_journal(run_dir / "journal.jsonl")
    alarms = [r.reason for r in contents.records if r.reason and "implausible" in r.reason]
    return alarms + [t.reason for t in contents.ties if not t.good]


@pytest.mark.extended
@pytest.mark.parametrize("seed", range(10))
@pytest.mark.parametrize("path", shipped_scenarios(), ids=lambda p: p.stem)
def test_no_false_alarm_on_any_shipped_scenario_and_seed(tmp_path, path, seed):
    run = rt.run_campaign(_clean(path), out=tmp_path / "run", seed=seed, progress=False,
                          rrd=False)
    assert _alarms(run.run_dir) == []
    assert run.completeness.complete, run.completeness.summary()


@pytest.mark.extended
@pytest.mark.parametrize("path", shipped_scenarios(), ids=lambda p: p.stem)
def test_a_silent_dut_is_caught_on_every_shipped_scenario(tmp_path, path):
    if not rt.load_scenario(path).health.enabled:
        pytest.skip(f"{path.stem} turns [health] off (it measures the rig's geometry, so the "
                    "twin's prediction is not its yardstick)")
    clean = rt.run_campaign(_clean(path), out=tmp_path / "clean", seed=0, progress=False,
                            rrd=False)
    strongest = max((r for r in clean.records if r.valid), key=lambda r: r.power_dbm)
    base = _clean(path, tie_every_points=0)
    # silent through every retake at that point, transmitting again before the next point
    health, acq = base.health, base.acquisition
    off_s = health.retakes * (acq.dwell_s + health.retake_wait_s) + 5.0
    scenario = replace(base, faults=FaultSpec(dut_off_at=(strongest.index,), dut_off_s=off_s))
    run = rt.run_campaign(scenario, out=tmp_path / "silent", seed=0, progress=False, rrd=False)
    at_point = [r for r in run.records if r.index == strongest.index]
    assert not any(r.valid for r in at_point), at_point  # neither polarization's reading
    co = [r for r in at_point if r.polarization == "theta"]
    # judged implausible, or (a scenario whose noise floor lies below power_min_dbm) refused
    # by the link-budget bound before the prediction is asked
    assert co[-1].status == "invalid", co
    assert "implausible" in co[-1].reason or "link-budget lower bound" in co[-1].reason, co
    summary = json.loads((run.run_dir / "metrics.json").read_text())
    assert strongest.index in summary["completeness"]["invalid"]
    # whatever else is invalid was read while the DUT was off (a point refused at once leaves
    # the rest of the silence to its neighbour), and nothing read then is valid
    off_from_s = at_point[0].lab_time_s - acq.dwell_s  # a fault record journals no dwell
    while_off = [r for r in run.records if r.dwell_s and r.status in ("measured", "invalid")
                 and r.lab_time_s - r.dwell_s < off_from_s + off_s]
    late = [r for r in while_off if r.lab_time_s - r.dwell_s >= off_from_s]
    assert late and not any(r.valid for r in late), late
    assert all(r.lab_time_s - r.dwell_s < off_from_s + off_s
               for r in run.records if r.status == "invalid"), run.completeness.summary()


def test_the_predictor_reads_a_requeued_measurement_once_its_last_reading():
    from raptar_twin.records import requeued_fault, TieRecord
    from raptar_twin.scenario.grid import scan_points

    scenario = rt.load_scenario(scenario_path("table4_8cm_20deg"))
    records = _fixture_records()
    tie = TieRecord(number=1, phi_deg=0.0, theta_deg=0.0, radius_m=0.08, power_dbm=-33.0,
                    drift_db=-3.0, good=False, lab_time_s=2000.0, records_before=72,
                    reason="drifted", requeued=((3, "theta"),))
    again = replace(records[3], power_dbm=records[3].power_dbm + 0.5, lab_time_s=2100.0)
    journal = [*records, requeued_fault(records[3], tie), again]
    check = PlausibilityCheck(scenario)
    inputs = check.predictor.inputs(journal, scan_points(scenario.grid))
    assert len(inputs) == 72
    assert [p.measured_dbm for p in inputs if p.index == 3] == [again.power_dbm]
