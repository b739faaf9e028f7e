"""journal.py: record schema, atomic append + resume, completeness, CSV export/reference import."""

from __future__ import annotations

import hashlib
import json
import math
import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from raptar_twin.analysis.reference_csv import load_reference_csv
from raptar_twin.campaign import journal as jr
from raptar_twin.campaign.journal import Journal, read_journal
from raptar_twin.campaign.scan_csv import SCAN_CSV_COLUMNS, export_scan_csv
from raptar_twin.errors import ScenarioError
from raptar_twin.files import write_json_atomic
from raptar_twin.records import (
    WALL_CLOCK_FIELDS,
    Completeness,
    PointRecord,
    check_completeness,
    done_indices,
    latest_by_index,
    point_key,
)
from raptar_twin.scenario.grid import scan_points
from raptar_twin.scenario.spec import parse_scenario
from raptar_twin.scenario.spec import scenario_text_hash as scenario_hash

# A real scenario: resume checks each record against the grid of the run's scenario copy.
# Index i < 36 is the point phi 10 i deg, theta 10 deg, radius 0.05 m (what measured() makes).
SCENARIO_TEXT = textwrap.dedent("""\
    name = "unit"

    [grid]
    order = "rows"

    [[grid.shells]]
    radius_m = 0.05
    dphi_deg = 10
    theta_deg = [10, 20]
""")
SHA256_OF_EMPTY = "e3b0c44298fc1c149afbf4c8996fb92427ae41e4649b934ca495991b7852b855"


def measured(index: int, phi: float = 0.0, theta: float = 10.0, radius: float = 0.05,
             power: float = -30.0, **kw) -> PointRecord:
    return PointRecord(index=index, phi_deg=phi, theta_deg=theta, radius_m=radius,
                       status="measured", power_dbm=power, valid=True, **kw)


def failed(index: int, status: str, phi: float = 0.0, theta: float = 10.0,
           reason: str = "why") -> PointRecord:
    return PointRecord(index=index, phi_deg=phi, theta_deg=theta, radius_m=0.05,
                       status=status, reason=reason)


def full_record(index: int) -> PointRecord:
    return PointRecord(
        index=index, phi_deg=10.0 * index, theta_deg=20.0, radius_m=0.05, status="measured",
        power_dbm=-31.25, reason=None, valid=True, lab_time_s=22.5 * index,
        wall_time_utc="2026-01-01T00:00:00.000+00:00", motion_s=1.5, settle_s=0.25,
        dwell_s=20.0, acquire_s=0.75, planning_ms=12.5, planner="RRTConnect",
        path_length_rad=0.5, home_fallback=False, q_rad=[0.1, -0.2, 0.3, -2.0, 0.1, 2.2, 0.6],
        probe_position_true_m=[0.44, 0.17, 0.175], noise_floor_dbm=-70.0)


# -- record schema -------------------------------------------------------------------------


def test_record_json_round_trip_is_exact_and_one_line():
    rec = full_record(3)
    line = rec.to_json()
    assert "\n" not in line
    assert PointRecord.from_json(line) == rec
    assert json.loads(line)["q_rad"] == [0.1, -0.2, 0.3, -2.0, 0.1, 2.2, 0.6]
    assert isinstance(rec.q_rad, tuple)  # frozen record is hashable
    assert hash(rec) == hash(PointRecord.from_json(line))


def test_record_coerces_numpy_scalars_to_canonical_json():
    rec = measured(np.int64(2), phi=np.float32(30.0), power=np.float64(-40.5),
                   q_rad=np.zeros(7), home_fallback=np.bool_(True))
    assert rec.to_json() == measured(2, phi=30.0, power=-40.5, q_rad=[0.0] * 7,
                                     home_fallback=True).to_json()
    assert type(rec.index) is int and type(rec.phi_deg) is float


@pytest.mark.parametrize("kwargs, field", [
    (dict(status="done"), "status"),
    (dict(status="measured", valid=True, power_dbm=None), "power_dbm"),
    (dict(status="measured", valid=False, power_dbm=-30.0), "valid"),
    (dict(status="invalid", valid=True, power_dbm=-30.0, reason="x"), "valid"),
    (dict(status="unreachable"), "reason"),
    (dict(status="measured", valid=True, power_dbm=float("nan")), "power_dbm"),
    (dict(status="measured", valid=True, power_dbm=-30.0, q_rad=[0.0] * 6), "q_rad"),
    (dict(status="measured", valid=True, power_dbm=-30.0, dwell_s=-1.0), "dwell_s"),
])
def test_record_rejects_inconsistent_fields(kwargs, field):
    base = dict(index=0, phi_deg=0.0, theta_deg=10.0, radius_m=0.05)
    with pytest.raises(ValueError, match=rf"^{field}"):
        PointRecord(**base, **kwargs)


def test_record_rejects_bad_coordinates():
    with pytest.raises(ValueError, match="theta_deg"):
        measured(0, theta=181.0)
    with pytest.raises(ValueError, match="radius_m"):
        measured(0, radius=0.0)
    with pytest.raises(ValueError, match="index"):
        measured(-1)
    with pytest.raises(ValueError, match="index"):
        measured(True)


def test_from_json_errors_name_source_and_field():
    with pytest.raises(ScenarioError) as exc:
        PointRecord.from_json('{"index": 0}', source="j.jsonl")
    assert exc.value.file == "j.jsonl" and exc.value.field == "phi_deg"
    data = measured(0).to_dict() | {"power_dBm": -3.0}
    with pytest.raises(ScenarioError) as exc:
        PointRecord.from_dict(data, source="j.jsonl")
    assert exc.value.field == "power_dBm" and "valid fields" in exc.value.problem
    data = measured(0).to_dict() | {"status": "weird"}
    with pytest.raises(ScenarioError) as exc:
        PointRecord.from_dict(data)
    assert exc.value.field == "status" and "unreachable" in exc.value.problem
    with pytest.raises(ScenarioError, match="invalid JSON"):
        PointRecord.from_json("{not json")


def test_deterministic_dict_drops_only_wall_clock():
    rec = full_record(1)
    d = rec.deterministic_dict()
    assert set(rec.to_dict()) - set(d) == set(WALL_CLOCK_FIELDS) == {"wall_time_utc", "planning_ms"}


record_strategy = st.builds(
    PointRecord,
    index=st.integers(0, 10_000),
    phi_deg=st.floats(0, 359.9),
    theta_deg=st.floats(0, 180),
    radius_m=st.floats(0.01, 1.0),
    status=st.just("measured"),
    power_dbm=st.floats(-150, 30),
    valid=st.just(True),
    lab_time_s=st.floats(0, 1e6),
    planning_ms=st.floats(0, 1e5),
    q_rad=st.none() | st.lists(st.floats(-3, 3), min_size=7, max_size=7),
    probe_position_true_m=st.none() | st.lists(st.floats(-2, 2), min_size=3, max_size=3),
    reason=st.none() | st.text(max_size=20),
    planner=st.text(max_size=10),
)


@settings(max_examples=60, deadline=None)
@given(record_strategy)
def test_round_trip_property(rec):
    line = rec.to_json()
    assert "\n" not in line
    assert PointRecord.from_json(line) == rec
    assert PointRecord.from_json(line).to_json() == line


def test_point_key_wraps_and_canonicalizes():
    assert point_key(360.0, 10.0, 0.05) == point_key(0.0, 10.0, 0.05) == (0.0, 10.0, 0.05)
    assert point_key(-10.0, 10.0, 0.05)[0] == 350.0
    assert point_key(-1e-12, 10.0, 0.05)[0] == 0.0
    assert str(point_key(-0.0, -0.0, 0.05)) == "(0.0, 0.0, 0.05)"
    assert point_key(10.0000001, 20.0000001, 0.0500000001) == (10.0, 20.0, 0.05)
    assert point_key(0.0, 0.0, 0.05) != point_key(90.0, 0.0, 0.05)  # pole not collapsed


def test_scenario_hash_is_sha256_of_text():
    assert scenario_hash("") == SHA256_OF_EMPTY
    assert scenario_hash("a\r\n") != scenario_hash("a\n")  # exact text, no normalization


# -- create / append / resume --------------------------------------------------------------


def make_run(tmp_path: Path, records=(), name="run") -> Path:
    run_dir = tmp_path / name
    with Journal.create(run_dir, SCENARIO_TEXT, scenario_hash(SCENARIO_TEXT),
                        {"seed": 7, "versions": {"numpy": np.__version__}}) as j:
        for r in records:
            j.append(r)
    return run_dir


def test_create_writes_scenario_copy_meta_and_empty_journal(tmp_path):
    run_dir = make_run(tmp_path)
    assert (run_dir / "scenario.toml").read_bytes() == SCENARIO_TEXT.encode()
    meta = json.loads((run_dir / "meta.json").read_text())
    assert meta["scenario_hash"] == scenario_hash(SCENARIO_TEXT)
    assert meta["seed"] == 7 and meta["journal_schema_version"] == jr.JOURNAL_SCHEMA_VERSION
    assert (run_dir / "journal.jsonl").read_bytes() == b""
    assert not [p for p in run_dir.iterdir() if p.name.endswith(".tmp")]


def test_create_refuses_existing_run_and_wrong_hash(tmp_path):
    run_dir = make_run(tmp_path)
    with pytest.raises(ScenarioError, match="already holds a run"):
        Journal.create(run_dir, SCENARIO_TEXT, scenario_hash(SCENARIO_TEXT), {})
    with pytest.raises(ScenarioError, match="scenario_hash"):
        Journal.create(tmp_path / "other", SCENARIO_TEXT, scenario_hash("x"), {})


def test_append_writes_one_fsynced_line_per_record(tmp_path, monkeypatch):
    synced: list[int] = []
    real_fsync = os.fsync

    def spy(fd):
        synced.append(fd)
        real_fsync(fd)

    with Journal.create(tmp_path / "run", SCENARIO_TEXT, scenario_hash(SCENARIO_TEXT),
                        {}) as j:
        monkeypatch.setattr(jr.os, "fsync", spy)
        for i in range(5):
            before = len(synced)
            j.append(measured(i, phi=10.0 * i))
            assert len(synced) == before + 1  # durable before append returns
            assert j.path.read_bytes().count(b"\n") == i + 1
    lines = (tmp_path / "run" / "journal.jsonl").read_text().splitlines()
    assert [PointRecord.from_json(line).index for line in lines] == [0, 1, 2, 3, 4]


def test_second_writer_is_refused_while_journal_open(tmp_path):
    run_dir = make_run(tmp_path)
    h = scenario_hash(SCENARIO_TEXT)
    state = Journal.resume(run_dir, h)
    try:
        with pytest.raises(ScenarioError, match="in use"):
            Journal.resume(run_dir, h)
    finally:
        state.journal.close()
    Journal.resume(run_dir, h).journal.close()  # lock released on close


@pytest.mark.parametrize("tail", [b'{"index": 3, "phi_d', b'{"index": 3, garbage\n',
                                  b"\x00\x00\x00"])
def test_resume_drops_torn_last_line_and_truncates(tmp_path, tail):
    records = [measured(i, phi=10.0 * i) for i in range(3)]
    run_dir = make_run(tmp_path, records)
    good = (run_dir / "journal.jsonl").read_bytes()
    with open(run_dir / "journal.jsonl", "ab") as fh:
        fh.write(tail)
    state = Journal.resume(run_dir, scenario_hash(SCENARIO_TEXT))
    with state.journal as j:
        assert state.dropped_bytes == len(tail)
        assert state.torn_tail is not None and state.torn_tail.startswith(tail[:3].decode(
            "utf-8", "replace"))
        assert state.records == tuple(records)
        assert state.done_indices == {0, 1, 2}
        assert j.path.read_bytes() == good
        j.append(measured(3, phi=30.0))
    contents = read_journal(run_dir / "journal.jsonl")
    assert contents.torn_tail is None
    assert [r.index for r in contents.records] == [0, 1, 2, 3]


def test_resume_of_clean_journal_changes_nothing(tmp_path):
    run_dir = make_run(tmp_path, [measured(0)])
    before = (run_dir / "journal.jsonl").read_bytes()
    state = Journal.resume(run_dir, scenario_hash(SCENARIO_TEXT))
    state.journal.close()
    assert state.torn_tail is None and state.dropped_bytes == 0
    assert (run_dir / "journal.jsonl").read_bytes() == before


def test_resume_refuses_other_scenario(tmp_path):
    run_dir = make_run(tmp_path)
    with pytest.raises(ScenarioError) as exc:
        Journal.resume(run_dir, scenario_hash(SCENARIO_TEXT + "# edited\n"))
    assert exc.value.file == str(run_dir / "meta.json")
    assert exc.value.field == "scenario_hash"
    assert "\n" not in str(exc.value)


def test_resume_refuses_tampered_scenario_copy_and_missing_meta(tmp_path):
    run_dir = make_run(tmp_path)
    (run_dir / "scenario.toml").write_text(SCENARIO_TEXT + "x = 1\n")
    with pytest.raises(ScenarioError, match="scenario copy"):
        Journal.resume(run_dir, scenario_hash(SCENARIO_TEXT))
    with pytest.raises(ScenarioError, match="not a raptar-twin run directory"):
        Journal.resume(tmp_path / "nothing", scenario_hash(SCENARIO_TEXT))


def test_corrupt_middle_line_is_an_error_not_silently_dropped(tmp_path):
    run_dir = make_run(tmp_path, [measured(0), measured(1, phi=10.0)])
    path = run_dir / "journal.jsonl"
    lines = path.read_bytes().split(b"\n")
    lines[0] = b'{"index": 0, broken'
    path.write_bytes(b"\n".join(lines))
    with pytest.raises(ScenarioError) as exc:
        Journal.resume(run_dir, scenario_hash(SCENARIO_TEXT))
    assert exc.value.field == "line 1"
    # A well-formed JSON line with a bad field names the line and the field.
    lines[0] = measured(0).to_json().replace('"status":"measured"', '"status":"meh"').encode()
    path.write_bytes(b"\n".join(lines))
    with pytest.raises(ScenarioError) as exc:
        read_journal(path)
    assert exc.value.field == "line 1.status"


def test_fault_points_are_retried_on_resume(tmp_path):
    run_dir = make_run(tmp_path, [measured(0), failed(1, "fault", phi=10.0),
                                  failed(2, "unreachable", phi=20.0),
                                  failed(3, "invalid", phi=30.0)])
    state = Journal.resume(run_dir, scenario_hash(SCENARIO_TEXT))
    state.journal.close()
    assert state.done_indices == {0, 2, 3}


def test_update_meta_merges_and_protects_hash(tmp_path):
    run_dir = make_run(tmp_path)
    with Journal.resume(run_dir, scenario_hash(SCENARIO_TEXT)).journal as j:
        j.update_meta({"as_built": {"dx_m": 0.001}})
        with pytest.raises(ScenarioError, match="cannot be changed"):
            j.update_meta({"scenario_hash": "0" * 64})
    meta = json.loads((run_dir / "meta.json").read_text())
    assert meta["as_built"] == {"dx_m": 0.001} and meta["seed"] == 7


WRITER_SCRIPT = textwrap.dedent("""
    import sys
    import time
    from raptar_twin.campaign.journal import Journal
    from raptar_twin.records import PointRecord
    from raptar_twin.scenario.grid import scan_points
    from raptar_twin.scenario.spec import parse_scenario, scenario_text_hash as scenario_hash
    text = sys.argv[2]
    j = Journal.create(sys.argv[1], text, scenario_hash(text), {})
    for p in scan_points(parse_scenario(text).grid):
        j.append(PointRecord(index=p.index, phi_deg=p.phi_deg, theta_deg=p.theta_deg,
                             radius_m=p.radius_m, status="measured",
                             power_dbm=-30.0 - p.index * 1e-3, valid=True, reason="x" * 200))
        if p.index == 19:
            print("ready", flush=True)
    time.sleep(60)  # the grid is far larger than what 0.2 s of fsync'd appends write
""")
# 0.5 deg rings from theta 1 to 90 deg: 64800 points, the writer is killed mid-grid.
WRITER_SCENARIO_TEXT = SCENARIO_TEXT.replace("dphi_deg = 10", "dphi_deg = 0.5").replace(
    "theta_deg = [10, 20]", "theta_deg = [" + ", ".join(str(t) for t in range(1, 91)) + "]")
KILL_AFTER_S = 0.2


def test_sigkilled_writer_leaves_a_resumable_journal(tmp_path):
    run_dir = tmp_path / "killed"
    proc = subprocess.Popen([sys.executable, "-c", WRITER_SCRIPT, str(run_dir),
                             WRITER_SCENARIO_TEXT],
                            stdout=subprocess.PIPE, text=True)
    try:
        assert proc.stdout.readline().strip() == "ready"
        time.sleep(KILL_AFTER_S)
    finally:
        proc.send_signal(signal.SIGKILL)
        proc.wait()
    state = Journal.resume(run_dir, scenario_hash(WRITER_SCENARIO_TEXT))
    with state.journal as j:
        n = len(state.records)
        assert n >= 20
        assert [r.index for r in state.records] == list(range(n))
        assert state.done_indices == set(range(n))
        following = scan_points(parse_scenario(WRITER_SCENARIO_TEXT).grid)[n]
        j.append(measured(n, phi=following.phi_deg, theta=following.theta_deg))
    data = (run_dir / "journal.jsonl").read_bytes()
    assert data.endswith(b"\n")
    assert len(read_journal(run_dir / "journal.jsonl").records) == n + 1


# -- duplicates and completeness -----------------------------------------------------------


def test_last_record_per_index_wins():
    first, second = measured(0, power=-30.0), measured(0, power=-31.0)
    assert latest_by_index([first, measured(1), second])[0] == second


def test_completeness_complete():
    records = [measured(i, phi=10.0 * i) for i in range(4)]
    c = check_completeness(records, range(4))
    assert c.complete and c.accounted and c.expected == 4
    assert c.summary().startswith("complete")


def test_completeness_flags_every_kind_of_problem():
    records = [measured(0), failed(1, "invalid"), failed(2, "unreachable"),
               failed(3, "fault"), measured(4), measured(4), measured(9)]
    c = check_completeness(records, range(6))
    assert c.missing == (3, 5)
    assert c.duplicated == (4,)
    assert c.invalid == (1,)
    assert c.unreachable == (2,)
    assert c.unexpected == (9,)
    assert not c.complete and not c.accounted
    for word in ("missing", "duplicated", "invalid", "unreachable", "unexpected"):
        assert word in c.summary()
    assert json.loads(json.dumps(c.to_json_dict()))["missing"] == [3, 5]


def test_fault_then_retry_is_not_a_duplicate():
    records = [measured(0), failed(1, "fault"), measured(1, phi=10.0)]
    c = check_completeness(records, range(2))
    assert c.complete and c.duplicated == ()
    assert done_indices(records) == {0, 1}


def test_unreachable_point_is_accounted_but_not_complete():
    c = check_completeness([measured(0), failed(1, "unreachable")], range(2))
    assert c.accounted and not c.complete


# -- exports and reference files -----------------------------------------------------------


def test_export_scan_csv_last_wins_sorted_and_reloadable(tmp_path):
    records = [measured(2, phi=20.0, power=-32.0), measured(0, power=-30.5),
               full_record(1), measured(0, power=-30.0)]
    path = export_scan_csv(records, tmp_path / "scan.csv")
    lines = path.read_text().splitlines()
    assert lines[0].split(",") == list(SCAN_CSV_COLUMNS)
    assert [line.split(",")[0] for line in lines[1:]] == ["0", "1", "2"]
    assert lines[1].split(",")[4] == "-30.0"
    assert "0.1,-0.2,0.3,-2.0,0.1,2.2,0.6" in lines[2]
    ref = load_reference_csv(path)
    assert ref == {(0.0, 10.0, 0.05): -30.0, (10.0, 20.0, 0.05): -31.25,
                   (20.0, 10.0, 0.05): -32.0}
    assert not [p for p in tmp_path.iterdir() if p.name.endswith(".tmp")]


def write(tmp_path: Path, text: str) -> Path:
    path = tmp_path / "ref.csv"
    path.write_text(text)
    return path


def test_load_reference_csv_accepts_any_column_order_and_extra_columns(tmp_path):
    path = write(tmp_path, "power_dbm,note,radius_m,theta_deg,phi_deg\n"
                           "-30.5,a,0.05,10,360\n-31,b,0.05,20,15\n\n")
    assert load_reference_csv(path) == {(0.0, 10.0, 0.05): -30.5, (15.0, 20.0, 0.05): -31.0}


@pytest.mark.parametrize("text, field, words", [
    ("phi_deg,theta_deg,radius_m\n0,0,0.05\n", "header", "power_dbm"),
    ("", "header", "empty"),
    ("phi_deg,theta_deg,radius_m,power_dbm\n", "row 1", "no data"),
    ("phi_deg,theta_deg,radius_m,power_dbm\n0,0,0.05,-30\n15,0,0.05,abc\n",
     "row 2.power_dbm", "'abc'"),
    ("phi_deg,theta_deg,radius_m,power_dbm\n0,0,0.05,nan\n", "row 1.power_dbm", "finite"),
    ("phi_deg,theta_deg,radius_m,power_dbm\n0,190,0.05,-30\n", "row 1.theta_deg", "180"),
    ("phi_deg,theta_deg,radius_m,power_dbm\n0,10,0,-30\n", "row 1.radius_m", "> 0"),
    ("phi_deg,theta_deg,radius_m,power_dbm\n0,10,0.05\n", "row 1", "3 fields"),
    ("phi_deg,theta_deg,radius_m,power_dbm\n0,10,0.05,-30\n360,10,0.05,-31\n", "row 2",
     "duplicate"),
    ("phi_deg,phi_deg,theta_deg,radius_m,power_dbm\n", "header", "twice"),
])
def test_load_reference_csv_errors_name_file_row_and_column(tmp_path, text, field, words):
    path = write(tmp_path, text)
    with pytest.raises(ScenarioError) as exc:
        load_reference_csv(path)
    assert exc.value.file == str(path)
    assert exc.value.field == field
    assert words in exc.value.problem
    assert "\n" not in str(exc.value)


def test_load_reference_csv_missing_file(tmp_path):
    with pytest.raises(ScenarioError, match="file not found"):
        load_reference_csv(tmp_path / "absent.csv")


def test_write_json_atomic_replaces_and_keeps_old_on_failure(tmp_path):
    path = tmp_path / "m.json"
    write_json_atomic(path, {"b": 1, "a": [1.5]})
    assert json.loads(path.read_text()) == {"a": [1.5], "b": 1}
    with pytest.raises(ValueError):
        write_json_atomic(path, {"bad": math.nan})
    assert json.loads(path.read_text()) == {"a": [1.5], "b": 1}
    assert [p.name for p in tmp_path.iterdir()] == ["m.json"]


def test_same_inputs_give_identical_journals_apart_from_wall_time(tmp_path):
    def run(name: str, stamp: str) -> list[str]:
        recs = [PointRecord(**(full_record(i).to_dict() | {"wall_time_utc": stamp}))
                for i in range(3)]
        run_dir = make_run(tmp_path, recs, name=name)
        return (run_dir / "journal.jsonl").read_text().splitlines()

    a = run("a", "2026-01-01T00:00:00.000+00:00")
    b = run("b", "2026-01-02T11:11:11.111+00:00")
    assert a != b
    strip = [PointRecord.from_json(x).deterministic_dict() for x in a]
    assert strip == [PointRecord.from_json(x).deterministic_dict() for x in b]


# -- decisions pinned down by mutation testing (records.py) ---------------------------------


MEASURED_KWARGS = {"index": 0, "phi_deg": 0.0, "theta_deg": 10.0, "radius_m": 0.05,
                   "status": "measured", "power_dbm": -30.0, "valid": True}


def completeness_of(**problems) -> Completeness:
    fields = {"expected": 3, "missing": (), "duplicated": (), "invalid": (), "unreachable": (),
              "unexpected": ()}
    return Completeness(**(fields | problems))


@pytest.mark.parametrize("problem, accounted", [
    ("missing", False), ("duplicated", False), ("unexpected", False),
    ("invalid", True), ("unreachable", True),
])
def test_each_problem_alone_decides_accounted_and_complete(problem, accounted):
    c = completeness_of(**{problem: (1,)})
    assert c.accounted is accounted
    assert c.complete is False
    assert completeness_of().complete is True and completeness_of().accounted is True


def test_journal_with_only_missing_points_is_neither_accounted_nor_complete():
    c = check_completeness([measured(0)], range(3))
    assert (c.missing, c.duplicated, c.unexpected) == ((1, 2), (), ())
    assert not c.accounted and not c.complete


def test_journal_with_only_a_duplicated_point_is_neither_accounted_nor_complete():
    c = check_completeness([measured(0), measured(1), measured(1)], range(2))
    assert (c.missing, c.duplicated, c.unexpected) == ((), (1,), ())
    assert not c.accounted and not c.complete


def test_journal_with_only_an_unexpected_point_is_neither_accounted_nor_complete():
    c = check_completeness([measured(0), measured(1), measured(5)], range(2))
    assert (c.missing, c.duplicated, c.unexpected) == ((), (), (5,))
    assert not c.accounted and not c.complete


def test_journal_with_only_an_invalid_point_is_accounted_but_not_complete():
    c = check_completeness([measured(0), failed(1, "invalid")], range(2))
    assert c.invalid == (1,) and c.accounted and not c.complete


def test_completeness_json_dict_has_exactly_the_documented_keys():
    c = completeness_of(expected=4, missing=(3,), duplicated=(2,), invalid=(1,),
                        unreachable=(0,), unexpected=(9,))
    assert c.to_json_dict() == {"expected": 4, "complete": False, "accounted": False,
                                "missing": [3], "duplicated": [2], "invalid": [1],
                                "unreachable": [0], "unexpected": [9]}
    assert completeness_of().to_json_dict() == {
        "expected": 3, "complete": True, "accounted": True, "missing": [], "duplicated": [],
        "invalid": [], "unreachable": [], "unexpected": []}


def test_summary_lists_at_most_ten_indices_then_the_count_of_the_rest():
    c = completeness_of(expected=20, missing=tuple(range(12)), invalid=(15,))
    assert c.summary() == ("incomplete (20 expected): 12 missing "
                           "[0, 1, 2, 3, 4, 5, 6, 7, 8, 9, ... (+2)]; 1 invalid [15]")


def test_summary_with_exactly_ten_or_eleven_indices():
    ten = completeness_of(expected=10, missing=tuple(range(10)))
    assert ten.summary() == "incomplete (10 expected): 10 missing [0, 1, 2, 3, 4, 5, 6, 7, 8, 9]"
    eleven = completeness_of(expected=11, unexpected=tuple(range(20, 31)))
    assert eleven.summary() == ("incomplete (11 expected): 11 unexpected "
                                "[20, 21, 22, 23, 24, 25, 26, 27, 28, 29, ... (+1)]")
    assert completeness_of(expected=7).summary() == (
        "complete: all 7 points measured once and valid")


def test_point_key_keeps_sub_degree_points_apart_at_the_declared_decimals():
    # 3 decimals for angles: 1e-2 deg apart -> distinct, 4e-4 deg apart -> the same key
    assert point_key(10.0004, 20.0, 0.05) == point_key(10.0, 20.0, 0.05)
    assert point_key(10.01, 20.0, 0.05) != point_key(10.0, 20.0, 0.05)
    assert point_key(10.01, 20.0, 0.05)[0] == 10.01
    assert point_key(10.4, 20.0, 0.05)[0] == 10.4
    assert point_key(10.0, 20.0004, 0.05) == point_key(10.0, 20.0, 0.05)
    assert point_key(10.0, 20.01, 0.05)[1] == 20.01
    assert point_key(10.0, 20.4, 0.05)[1] == 20.4
    # 5 decimals for the radius: 1e-5 m apart -> distinct, 4e-6 m apart -> the same key
    assert point_key(0.0, 20.0, 0.050004) == point_key(0.0, 20.0, 0.05)
    assert point_key(0.0, 20.0, 0.05001)[2] == 0.05001


def test_point_key_radius_negative_zero_prints_as_zero():
    key = point_key(0.0, 10.0, -1e-9)  # rounds to -0.0
    assert str(key) == "(0.0, 10.0, 0.0)"
    assert math.copysign(1.0, key[2]) == 1.0


@pytest.mark.parametrize("field_name, value", [
    ("phi_deg", True), ("phi_deg", "10.0"), ("theta_deg", "20"), ("radius_m", False),
    ("lab_time_s", "1.5"), ("motion_s", True), ("power_dbm", "-30"),
    ("noise_floor_dbm", True),
])
def test_numbers_given_as_bool_or_string_are_rejected(field_name, value):
    kwargs = MEASURED_KWARGS | {field_name: value}
    with pytest.raises(ValueError, match=rf"^{field_name}: expected a number, got "):
        PointRecord(**kwargs)


@pytest.mark.parametrize("field_name", ["phi_deg", "lab_time_s", "dwell_s", "path_length_rad"])
def test_required_number_given_as_none_is_rejected(field_name):
    kwargs = MEASURED_KWARGS | {field_name: None}
    with pytest.raises(ValueError, match=rf"^{field_name}: required, got None$"):
        PointRecord(**kwargs)


def test_optional_numbers_accept_none():
    rec = PointRecord(index=0, phi_deg=0.0, theta_deg=10.0, radius_m=0.05,
                      status="unreachable", reason="ik", power_dbm=None, noise_floor_dbm=None)
    assert rec.power_dbm is None and rec.noise_floor_dbm is None


@pytest.mark.parametrize("field_name, value", [("valid", "yes"), ("valid", 1),
                                               ("home_fallback", "no"), ("home_fallback", 0)])
def test_flags_must_be_real_booleans(field_name, value):
    kwargs = MEASURED_KWARGS | {field_name: value}
    with pytest.raises(ValueError, match=rf"^{field_name}: expected true/false, got "):
        PointRecord(**kwargs)


@pytest.mark.parametrize("field_name, value", [("reason", 5), ("wall_time_utc", 1.0),
                                               ("planner", ["RRTConnect"])])
def test_text_fields_must_be_strings(field_name, value):
    kwargs = MEASURED_KWARGS | {"status": "invalid", "valid": False, "reason": "out of bounds",
                                field_name: value}
    with pytest.raises(ValueError, match=rf"^{field_name}: expected a string, got "):
        PointRecord(**kwargs)


def test_vector_errors_name_the_vector_and_the_element():
    with pytest.raises(ValueError, match=r"^q_rad: expected a list of 7 numbers, got 5$"):
        measured(0, q_rad=5)
    with pytest.raises(ValueError, match=r"^q_rad\[6\]: expected a number, got 'x'$"):
        measured(0, q_rad=[0.0] * 6 + ["x"])
    with pytest.raises(ValueError, match=r"^probe_position_true_m: expected 3 numbers, got 2$"):
        measured(0, probe_position_true_m=[0.1, 0.2])
    with pytest.raises(ValueError, match=r"^probe_position_true_m\[1\]: required, got None$"):
        measured(0, probe_position_true_m=[0.1, None, 0.2])


def test_probe_position_is_kept_as_a_tuple_and_none_stays_none():
    rec = measured(0, probe_position_true_m=[0.44, 0.17, 0.175])
    assert rec.probe_position_true_m == (0.44, 0.17, 0.175)
    assert measured(0).probe_position_true_m is None
    assert measured(0).q_rad is None


def test_to_dict_turns_vectors_into_lists():
    d = full_record(1).to_dict()
    assert d["q_rad"] == [0.1, -0.2, 0.3, -2.0, 0.1, 2.2, 0.6]
    assert d["probe_position_true_m"] == [0.44, 0.17, 0.175]
    assert type(d["q_rad"]) is list and type(d["probe_position_true_m"]) is list


def test_to_json_keeps_non_ascii_text_unescaped():
    rec = failed(0, "invalid", reason="Überlast µW")
    assert '"reason":"Überlast µW"' in rec.to_json()


def test_to_json_refuses_a_non_finite_value_that_bypassed_validation():
    rec = measured(0)
    object.__setattr__(rec, "power_dbm", math.nan)  # simulate a corrupted record
    with pytest.raises(ValueError):
        rec.to_json()


def test_error_messages_name_the_expected_value():
    with pytest.raises(ValueError) as exc:
        PointRecord(index=0, phi_deg=0.0, theta_deg=10.0, radius_m=0.05, status="done")
    assert str(exc.value) == ("status: unknown 'done'; valid choices: measured, invalid, "
                              "unreachable, fault")
    with pytest.raises(ValueError) as exc:
        PointRecord(index=0, phi_deg=0.0, theta_deg=10.0, radius_m=0.05, status="measured",
                    power_dbm=-30.0, valid=False)
    assert str(exc.value) == "valid: must be True for status 'measured'"
    with pytest.raises(ValueError) as exc:
        PointRecord(index=0, phi_deg=0.0, theta_deg=10.0, radius_m=0.05, status="invalid",
                    power_dbm=-30.0, reason="x", valid=True)
    assert str(exc.value) == "valid: must be False for status 'invalid'"


def test_from_dict_errors_carry_source_field_and_problem():
    with pytest.raises(ScenarioError) as exc:
        PointRecord.from_dict([1, 2], source="j.jsonl")
    assert (exc.value.file, exc.value.field) == ("j.jsonl", "record")
    assert exc.value.problem == "expected a JSON object, got [1, 2]"
    with pytest.raises(ScenarioError) as exc:
        PointRecord.from_json("[1, 2]", source="j.jsonl")
    assert (exc.value.file, exc.value.field) == ("j.jsonl", "record")

    data = measured(0).to_dict() | {"extra": 1}
    with pytest.raises(ScenarioError) as exc:
        PointRecord.from_dict(data, source="j.jsonl")
    assert (exc.value.file, exc.value.field) == ("j.jsonl", "extra")
    names = ("index, phi_deg, theta_deg, radius_m, status, power_dbm, reason, valid, "
             "lab_time_s, wall_time_utc, motion_s, settle_s, dwell_s, acquire_s, planning_ms, "
             "planner, path_length_rad, home_fallback, q_rad, probe_position_true_m, "
             "noise_floor_dbm, dwell_increments_db, polarization, sha256")
    assert exc.value.problem == "unknown record field; valid fields: " + names

    with pytest.raises(ScenarioError) as exc:
        PointRecord.from_dict({"index": 0, "phi_deg": 0.0}, source="j.jsonl")
    assert (exc.value.file, exc.value.field, exc.value.problem) == (
        "j.jsonl", "theta_deg", "missing required field")

    data = measured(0).to_dict() | {"dwell_s": -1.0}
    with pytest.raises(ScenarioError) as exc:
        PointRecord.from_dict(data, source="j.jsonl")
    assert (exc.value.file, exc.value.field, exc.value.problem) == (
        "j.jsonl", "dwell_s", "must be >= 0, got -1.0")


def test_from_dict_and_from_json_default_sources():
    with pytest.raises(ScenarioError) as exc:
        PointRecord.from_dict({"index": 0})
    assert exc.value.file == "<record>"
    with pytest.raises(ScenarioError) as exc:
        PointRecord.from_json("{not json")
    assert (exc.value.file, exc.value.field) == ("<json>", "record")
    assert exc.value.problem.startswith("invalid JSON: ")
    with pytest.raises(ScenarioError) as exc:
        PointRecord.from_json('{"index": 0}')
    assert (exc.value.file, exc.value.field) == ("<json>", "phi_deg")


def test_utc_now_iso_is_utc_with_milliseconds():
    import re
    from datetime import UTC, datetime, timedelta

    from raptar_twin.records import utc_now_iso

    before = datetime.now(UTC)
    stamp = utc_now_iso()
    after = datetime.now(UTC)
    assert re.fullmatch(r"\d{4}-\d\d-\d\dT\d\d:\d\d:\d\d\.\d{3}\+00:00", stamp)
    parsed = datetime.fromisoformat(stamp)
    assert parsed.utcoffset() == timedelta(0)
    assert before - timedelta(milliseconds=1) <= parsed <= after


def test_integer_too_large_for_a_float_is_a_scenario_error_naming_the_field():
    line = measured(0).to_json().replace('"phi_deg":0.0', '"phi_deg":1' + "0" * 400)
    assert '"phi_deg":1000' in line
    with pytest.raises(ScenarioError) as exc:
        PointRecord.from_json(line, source="j.jsonl")
    assert (exc.value.file, exc.value.field) == ("j.jsonl", "phi_deg")


# -- added: journal decisions pinned down by mutation testing ------------------------------


def test_corrupt_line_in_the_middle_is_refused_with_its_own_line_number(tmp_path):
    run_dir = make_run(tmp_path, [measured(i, phi=10.0 * i) for i in range(4)])
    path = run_dir / "journal.jsonl"
    lines = path.read_bytes().split(b"\n")
    lines[2] = b'{"index": 2, broken'
    path.write_bytes(b"\n".join(lines))
    with pytest.raises(ScenarioError) as exc:
        read_journal(path)
    assert exc.value.field == "line 3"
    assert exc.value.file == str(path)
    with pytest.raises(ScenarioError) as exc:
        Journal.resume(run_dir, scenario_hash(SCENARIO_TEXT))
    assert exc.value.field == "line 3"
    assert path.read_bytes() == b"\n".join(lines)  # nothing truncated on refusal


def test_resume_refuses_another_journal_schema_version_and_accepts_a_missing_one(tmp_path):
    run_dir = make_run(tmp_path)
    meta = json.loads((run_dir / "meta.json").read_text())
    write_json_atomic(run_dir / "meta.json", {**meta, "journal_schema_version": 99})
    with pytest.raises(ScenarioError) as exc:
        Journal.resume(run_dir, scenario_hash(SCENARIO_TEXT))
    assert exc.value.field == "journal_schema_version"
    assert exc.value.file == str(run_dir / "meta.json")
    del meta["journal_schema_version"]  # older runs: the current version is assumed
    write_json_atomic(run_dir / "meta.json", meta)
    Journal.resume(run_dir, scenario_hash(SCENARIO_TEXT)).journal.close()


# -- tamper evidence: checksums, coordinates against the grid, second records --------------


def _lines(run_dir: Path) -> list[bytes]:
    return (run_dir / "journal.jsonl").read_bytes().splitlines(keepends=True)


def _write_lines(run_dir: Path, lines: list[bytes]) -> Path:
    path = run_dir / "journal.jsonl"
    path.write_bytes(b"".join(lines))
    return path


def _refusal(run_dir: Path, grid=None) -> ScenarioError:
    with pytest.raises(ScenarioError) as exc:
        read_journal(run_dir / "journal.jsonl", grid)
    return exc.value


def _grid():
    return scan_points(parse_scenario(SCENARIO_TEXT).grid)


def _resume_refused(run_dir: Path) -> ScenarioError:
    before = {p.name: p.read_bytes() for p in run_dir.iterdir()}
    with pytest.raises(ScenarioError) as exc:
        Journal.resume(run_dir, scenario_hash(SCENARIO_TEXT))
    assert {p.name: p.read_bytes() for p in run_dir.iterdir()} == before
    return exc.value


def test_each_line_ends_with_the_checksum_of_its_canonical_content():
    rec = full_record(3)
    line = rec.to_json()
    body, _, tail = line.rpartition(',"sha256":')
    assert tail == f'"{rec.checksum()}"}}' and len(rec.checksum()) == 16
    assert rec.checksum() == hashlib.sha256((body + "}").encode()).hexdigest()[:16]
    assert "sha256" not in rec.to_dict() and "sha256" not in rec.deterministic_dict()
    assert json.loads(line) == rec.to_dict() | {"sha256": rec.checksum()}
    assert PointRecord.from_json(line) == rec  # not a field: equality and hash ignore it
    assert full_record(3).checksum() != full_record(4).checksum()


@pytest.mark.parametrize("old, new", [
    ('"power_dbm":-31.25', '"power_dbm":-31.75'),
    ('"phi_deg":30.0', '"phi_deg":40.0'),
    ('"planner":"RRTConnect"', '"planner":"PRM"'),
    ('"wall_time_utc":"2026-01-01T00:00:00.000+00:00"',
     '"wall_time_utc":"2026-01-01T00:00:01.000+00:00"'),
])
def test_an_edited_field_fails_the_checksum(old, new):
    line = full_record(3).to_json()
    assert old in line
    with pytest.raises(ScenarioError) as exc:
        PointRecord.from_json(line.replace(old, new), source="j.jsonl")
    assert (exc.value.file, exc.value.field) == ("j.jsonl", "sha256")
    assert "does not match the record's content" in exc.value.problem


def test_the_checksum_covers_content_not_spelling():
    rec = measured(1, phi=10.0)
    respelled = json.dumps(json.loads(rec.to_json()), indent=1).replace("10.0", "10")
    assert PointRecord.from_json(respelled) == rec


@pytest.mark.parametrize("value", ["ABCDEF0123456789", "abc", "0123456789abcdefg", 12, None])
def test_a_malformed_checksum_is_refused(value):
    data = json.loads(measured(0).to_json()) | {"sha256": value}
    with pytest.raises(ScenarioError) as exc:
        PointRecord.from_dict(data)
    assert exc.value.field == "sha256" and "16 lowercase hex digits" in exc.value.problem


def test_a_record_without_checksum_is_accepted_unless_required():
    data = measured(0).to_dict()  # what version 1 journals (and the test fixture) hold
    assert PointRecord.from_dict(data) == measured(0)
    with pytest.raises(ScenarioError) as exc:
        PointRecord.from_dict(data, source="j.jsonl", require_checksum=True)
    assert (exc.value.field, exc.value.problem.split(":")[0]) == ("sha256", "missing")


@pytest.mark.parametrize("old, new, field", [
    (b'"power_dbm":-30.0', b'"power_dbm":-30.1', "line 3.sha256"),  # one power digit
    (b'"phi_deg":20.0', b'"phi_deg":25.0', "line 3.phi_deg"),  # named by the grid check
])
def test_an_edited_middle_line_is_refused_with_its_line_and_field(tmp_path, old, new, field):
    run_dir = make_run(tmp_path, [measured(i, phi=10.0 * i) for i in range(5)])
    lines = _lines(run_dir)
    assert old in lines[2]
    lines[2] = lines[2].replace(old, new)
    path = _write_lines(run_dir, lines)
    exc = _refusal(run_dir, _grid())
    assert (exc.file, exc.field) == (str(path), field)
    assert str(exc).startswith(f"{path}: {field}: ") and "\n" not in str(exc)
    assert _resume_refused(run_dir).field == field


@pytest.mark.parametrize("kwargs, field, words", [
    (dict(phi=15.0), "phi_deg", "15.0 is not grid point 2's phi_deg (20.0)"),
    (dict(phi=20.0, theta=20.0), "theta_deg", "(10.0)"),
    (dict(phi=20.0, radius=0.06), "radius_m", "(0.05)"),
])
def test_coordinates_that_are_not_the_grid_point_of_the_index_are_refused(
        tmp_path, kwargs, field, words):
    # A consistent checksum: the record was written so (a bug, or an edit that re-hashed).
    run_dir = make_run(tmp_path, [measured(0), measured(1, phi=10.0), measured(2, **kwargs)])
    assert PointRecord.from_json(_lines(run_dir)[2].decode(), require_checksum=True).index == 2
    exc = _refusal(run_dir, _grid())
    assert exc.field == f"line 3.{field}" and words in exc.problem
    assert _resume_refused(run_dir).field == f"line 3.{field}"


def test_an_index_outside_the_grid_is_refused(tmp_path):
    run_dir = make_run(tmp_path, [measured(0), measured(72, phi=0.0)])
    exc = _refusal(run_dir, _grid())
    assert exc.field == "line 2.index" and exc.problem == (
        "72 is not a point of the run's grid (indices 0..71)")


def test_coordinates_match_by_point_key():
    grid = _grid()
    within = [measured(0, phi=360.0), measured(1, phi=10.0 + 4e-4, radius=0.05 + 4e-6),
              measured(36, phi=0.0, theta=20.0)]
    for rec in within:
        jr._check_grid_point(rec, {p.index: point_key(p.phi_deg, p.theta_deg, p.radius_m)
                                   for p in grid})


def test_a_duplicated_line_is_refused_naming_both_lines(tmp_path):
    run_dir = make_run(tmp_path, [measured(i, phi=10.0 * i) for i in range(5)])
    lines = _lines(run_dir)
    lines.insert(4, lines[1])  # a stray paste: index 1 again, checksum and coordinates fine
    _write_lines(run_dir, lines)
    for grid in (None, _grid()):
        exc = _refusal(run_dir, grid)
        assert exc.field == "line 5.index"
        assert exc.problem.startswith("point 1 was already settled (line 2)")
    assert _resume_refused(run_dir).field == "line 5.index"


@pytest.mark.parametrize("second", [measured(1, phi=10.0, power=-31.0),
                                    failed(1, "fault", phi=10.0),
                                    failed(1, "invalid", phi=10.0)])
def test_nothing_follows_a_settled_record_of_its_point(tmp_path, second):
    run_dir = make_run(tmp_path, [measured(0), measured(1, phi=10.0)])
    with Journal.resume(run_dir, scenario_hash(SCENARIO_TEXT)).journal as j:
        with pytest.raises(ValueError, match="point 1 is already settled"):
            j.append(second)  # the writer refuses what the reader would
    assert len(_lines(run_dir)) == 2


def test_faults_then_a_retry_are_a_legitimate_journal(tmp_path):
    records = [measured(0), failed(1, "fault", phi=10.0), failed(1, "fault", phi=10.0),
               measured(1, phi=10.0), failed(2, "fault", phi=20.0)]
    run_dir = make_run(tmp_path, records)
    assert read_journal(run_dir / "journal.jsonl", _grid()).records == tuple(records)
    state = Journal.resume(run_dir, scenario_hash(SCENARIO_TEXT))
    with state.journal as j:
        assert state.done_indices == {0, 1}
        j.append(measured(2, phi=20.0))
    contents = read_journal(run_dir / "journal.jsonl", _grid())
    assert check_completeness(contents.records, range(3)).complete


def test_blank_lines_are_skipped_anywhere_and_still_count_as_lines(tmp_path):
    records = [measured(i, phi=10.0 * i) for i in range(3)]
    run_dir = make_run(tmp_path, records)
    lines = _lines(run_dir)
    blank = [b"\n", lines[0], b"   \n", lines[1], b"\r\n", b"\t\n", lines[2], b"\n"]
    path = _write_lines(run_dir, blank)
    contents = read_journal(path, _grid())
    assert contents.records == tuple(records) and contents.torn_tail is None
    assert contents.good_bytes == len(path.read_bytes())
    state = Journal.resume(run_dir, scenario_hash(SCENARIO_TEXT))
    with state.journal as j:
        assert state.dropped_bytes == 0
        j.append(measured(3, phi=30.0))
    assert [r.index for r in read_journal(path).records] == [0, 1, 2, 3]
    blank[6] = blank[6].replace(b'"power_dbm":-30.0', b'"power_dbm":-30.5')
    _write_lines(run_dir, blank)
    assert _refusal(run_dir).field == "line 7.sha256"  # blank lines are counted


def test_a_torn_last_line_after_blank_lines_is_still_dropped(tmp_path):
    run_dir = make_run(tmp_path, [measured(0)])
    good = (run_dir / "journal.jsonl").read_bytes() + b"\n"
    (run_dir / "journal.jsonl").write_bytes(good + measured(1, phi=10.0).to_json()[:40].encode())
    state = Journal.resume(run_dir, scenario_hash(SCENARIO_TEXT))
    state.journal.close()
    assert state.dropped_bytes == 40 and (run_dir / "journal.jsonl").read_bytes() == good


def _strip_checksums(run_dir: Path) -> None:
    lines = [json.loads(line) for line in _lines(run_dir) if line.strip()]
    _write_lines(run_dir, [(json.dumps({k: v for k, v in d.items() if k != "sha256"})
                            + "\n").encode() for d in lines])


def _set_version(run_dir: Path, version) -> None:
    meta = json.loads((run_dir / "meta.json").read_text())
    write_json_atomic(run_dir / "meta.json", {**meta, "journal_schema_version": version})


def test_current_layout_requires_the_checksum_and_version_1_runs_stay_readable(tmp_path):
    records = [measured(i, phi=10.0 * i) for i in range(3)]
    run_dir = make_run(tmp_path, records)
    _strip_checksums(run_dir)
    assert jr.JOURNAL_SCHEMA_VERSION == 2
    exc = _refusal(run_dir)
    assert exc.field == "line 1.sha256" and exc.problem.startswith("missing")
    _set_version(run_dir, 1)  # a run made before the checksums: read, still grid-checked
    assert read_journal(run_dir / "journal.jsonl", _grid()).records == tuple(records)
    lines = _lines(run_dir)
    lines[1] = lines[1].replace(b'"phi_deg": 10.0', b'"phi_deg": 15.0')
    _write_lines(run_dir, lines)
    assert _refusal(run_dir, _grid()).field == "line 2.phi_deg"
    exc = _resume_refused(run_dir)  # but not appended to: it would mix two layouts
    assert exc.field == "journal_schema_version" and exc.file == str(run_dir / "meta.json")
    assert "appends only to version 2 journals (report and compare read versions 1, 2)" in \
        exc.problem


@pytest.mark.parametrize("version", [3, 0, "2", True, [2]])
def test_a_layout_this_version_cannot_read_is_refused_on_read(tmp_path, version):
    run_dir = make_run(tmp_path, [measured(0)])
    _set_version(run_dir, version)
    exc = _refusal(run_dir)
    assert (exc.file, exc.field) == (str(run_dir / "meta.json"), "journal_schema_version")
    assert exc.problem == f"is {version!r}, this version reads 1, 2"


def test_by_default_the_grid_is_that_of_the_run_directory_scenario_copy(tmp_path):
    run_dir = make_run(tmp_path, [measured(0), measured(1, phi=15.0)])
    assert _refusal(run_dir).field == "line 2.phi_deg"
    (run_dir / "scenario.toml").write_text(SCENARIO_TEXT.replace("[10, 20]", "[10]"))
    exc = _refusal(run_dir)  # a copy that is not the run's scenario gives no grid to trust
    assert (exc.file, exc.field) == (str(run_dir / "scenario.toml"), "scenario_hash")
    (run_dir / "scenario.toml").unlink()  # no copy: the grid is unknown, checksums still hold
    assert len(read_journal(run_dir / "journal.jsonl").records) == 2
    lines = _lines(run_dir)
    lines[1] = lines[1].replace(b'"phi_deg":15.0', b'"phi_deg":10.0')
    _write_lines(run_dir, lines)
    assert _refusal(run_dir).field == "line 2.sha256"
