"""Tie records in the journal: written and read back as their own line kind, a bad tie's re-queues
standing as fault records at its line (so the measurement may be taken again, and a resume
does), every refusal naming the line and field, and journals without ties read as before."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from raptar_twin.campaign.journal import Journal, read_journal
from raptar_twin.errors import ScenarioError
from raptar_twin.records import PointRecord, TieRecord, check_completeness, done_keys

FIXTURE = Path(__file__).resolve().parents[1] / "fixtures" / "journal_table4_8cm_seed0.jsonl"
SCENARIO = """name = "ties"
[grid]
[[grid.shells]]
radius_m = 0.08
dphi_deg = 90
theta_deg = [20]
"""
PHIS = (0.0, 90.0, 180.0, 270.0)


def measured(index: int, power_dbm: float = -30.0) -> PointRecord:
    return PointRecord(index=index, phi_deg=PHIS[index], theta_deg=20.0, radius_m=0.08,
                       status="measured", power_dbm=power_dbm, valid=True,
                       lab_time_s=10.0 * (index + 1))


def tie(number: int, records_before: int, *, drift_db: float | None = 0.0,
        requeued=()) -> TieRecord:
    good = not requeued and (drift_db is None or abs(drift_db) <= 1.0)
    return TieRecord(number=number, phi_deg=0.0, theta_deg=0.0, radius_m=0.08,
                     power_dbm=-30.0 + (drift_db or 0.0), drift_db=drift_db, good=good,
                     lab_time_s=5.0 + number, records_before=records_before,
                     reason=None if good else "tie point drifted", requeued=requeued)


def new_journal(tmp_path) -> Journal:
    from raptar_twin.scenario.spec import scenario_text_hash

    return Journal.create(tmp_path / "run", SCENARIO, scenario_text_hash(SCENARIO), {})


def test_a_tie_record_round_trips_through_its_line():
    t = tie(3, 2, drift_db=-2.5, requeued=((0, "theta"), (1, "theta")))
    line = json.loads(t.to_json())
    assert line["kind"] == "tie" and line["requeued"] == [[0, "theta"], [1, "theta"]]
    assert TieRecord.from_dict(line) == t


def test_a_bad_tie_requeues_at_its_line_and_the_measurement_is_taken_again(tmp_path):
    with new_journal(tmp_path) as journal:
        journal.append_tie(tie(0, 0, drift_db=None))
        for i in range(3):
            journal.append(measured(i))
        journal.append_tie(tie(1, 3, drift_db=-2.0, requeued=((1, "theta"), (2, "theta"))))
        assert done_keys(journal.records) == {(0, "theta")}
        with pytest.raises(ValueError, match="point 0 is already settled"):
            journal.append(measured(0))
        journal.append(measured(1, -30.5))
        journal.append(measured(2, -30.6))
        journal.append(measured(3))
        in_memory = journal.records
    contents = read_journal(tmp_path / "run" / "journal.jsonl")
    assert contents.records == in_memory  # the reader stands for the re-queues as the writer did
    assert [t.number for t in contents.ties] == [0, 1]
    statuses = [(r.index, r.status) for r in contents.records]
    assert statuses == [(0, "measured"), (1, "measured"), (2, "measured"), (1, "fault"),
                        (2, "fault"), (1, "measured"), (2, "measured"), (3, "measured")]
    assert contents.records[3].reason == "re-queued by tie 1: tie point drifted"
    completeness = check_completeness(contents.records, range(4))
    assert completeness.complete, completeness.summary()  # re-measured, not duplicated


def test_a_resume_after_a_bad_tie_measures_the_requeued_points(tmp_path):
    from raptar_twin.scenario.spec import scenario_text_hash

    with new_journal(tmp_path) as journal:
        journal.append_tie(tie(0, 0, drift_db=None))
        for i in range(2):
            journal.append(measured(i))
        journal.append_tie(tie(1, 2, drift_db=3.0, requeued=((0, "theta"), (1, "theta"))))
    state = Journal.resume(tmp_path / "run", scenario_text_hash(SCENARIO))
    try:
        assert state.done_keys == frozenset()  # both re-queued: a resume measures them again
        assert len(state.ties) == 2 and state.journal.ties == state.ties
    finally:
        state.journal.close()


def _journal_lines(tmp_path) -> list[str]:
    with new_journal(tmp_path) as journal:
        journal.append_tie(tie(0, 0, drift_db=None))
        journal.append(measured(0))
        journal.append_tie(tie(1, 1, drift_db=-2.0, requeued=((0, "theta"),)))
    return (tmp_path / "run" / "journal.jsonl").read_text().splitlines()


def _rewrite(tmp_path, lines: list[str]) -> Path:
    path = tmp_path / "run" / "journal.jsonl"
    path.write_text("\n".join(lines) + "\n")
    return path


def _rehashed(data: dict) -> str:
    data = {k: v for k, v in data.items() if k not in ("sha256", "kind")}
    return TieRecord(**{**data, "requeued": tuple(tuple(k) for k in data["requeued"])}).to_json()


@pytest.mark.parametrize(("edit", "where", "words"), [
    (lambda d: d | {"drift_db": -0.5}, "line 3.sha256", "does not match the tie record"),
    (lambda d: json.loads(_rehashed(d | {"records_before": 0})), "line 3.records_before",
     "is 0, but 1 point records precede the line"),
    (lambda d: json.loads(_rehashed(d | {"requeued": [[1, "theta"]]})), "line 3.requeued",
     "re-queues point 1, which is not settled"),
    (lambda d: d | {"requeued": [[0, "sideways"]]}, "line 3.requeued[0]",
     "expected [index >= 0, one of theta, phi]"),
    (lambda d: d | {"colour": "red"}, "line 3.colour", "unknown tie record field"),
])
def test_an_edited_tie_line_is_refused_naming_line_and_field(tmp_path, edit, where, words):
    lines = _journal_lines(tmp_path)
    lines[2] = json.dumps(edit(json.loads(lines[2])))
    path = _rewrite(tmp_path, lines)
    with pytest.raises(ScenarioError) as refused:
        read_journal(path)
    assert refused.value.field == where and words in refused.value.problem, str(refused.value)


def test_a_journal_without_ties_reads_as_before():
    contents = read_journal(FIXTURE)
    lines = FIXTURE.read_text().splitlines()
    assert contents.ties == () and len(contents.records) == len(lines) == 72
    assert [r.to_json() for r in contents.records] == lines


def test_a_good_tie_requeues_nothing_and_a_bad_one_says_why():
    with pytest.raises(Exception, match="a good tie re-queues nothing"):
        TieRecord(number=1, phi_deg=0.0, theta_deg=0.0, radius_m=0.08, power_dbm=-30.0,
                  drift_db=0.0, good=True, lab_time_s=1.0, records_before=1,
                  requeued=((0, "theta"),))
    with pytest.raises(Exception, match="required for a bad tie"):
        TieRecord(number=1, phi_deg=0.0, theta_deg=0.0, radius_m=0.08, power_dbm=-33.0,
                  drift_db=-3.0, good=False, lab_time_s=1.0, records_before=1)
