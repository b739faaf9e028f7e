"""``[health]``: the validator's edges for every field (at a bound accepted, just outside refused
with its one-line message; unknown keys and wrong types likewise), and the limits the checks
apply, each at, just below and just above its value: the plausibility threshold and the tie
drift limit."""

from __future__ import annotations

import pytest

import raptar_twin as rt
from raptar_twin.campaign.health import Prediction, TieMonitor
from raptar_twin.exit_codes import EXIT_BAD_INPUT
from raptar_twin.records import PointRecord, TieRecord
from raptar_twin.scenario.health_spec import HealthSpec

from ..cli_helpers import run_cli

GRID = """name = "health_edges"
[grid]
[[grid.shells]]
radius_m = 0.08
dphi_deg = 90
theta_deg = [20]
"""

EDGES = [
    ("plausibility_sigma", "1.0", "0.999", "must be >= 1.0, got 0.999"),
    ("plausibility_sigma", "100.0", "100.001", "must be <= 100.0, got 100.001"),
    ("plausibility_margin_db", "0.0", "-0.001", "must be >= 0.0, got -0.001"),
    ("plausibility_margin_db", "60.0", "60.001", "must be <= 60.0, got 60.001"),
    ("retakes", "0", "-1", "must be >= 0, got -1"),
    ("retakes", "10", "11", "must be <= 10, got 11"),
    ("retake_wait_s", "0.0", "-0.001", "must be >= 0.0, got -0.001"),
    ("retake_wait_s", "3600.0", "3600.001", "must be <= 3600.0, got 3600.001"),
    ("tie_every_points", "0", "-1", "must be >= 0, got -1"),
    ("tie_every_points", "100000", "100001", "must be <= 100000, got 100001"),
    ("tie_phi_deg", "-360.0", "-360.001", "must be >= -360.0, got -360.001"),
    ("tie_phi_deg", "360.0", "360.001", "must be <= 360.0, got 360.001"),
    ("tie_theta_deg", "0.0", "-0.001", "must be >= 0.0, got -0.001"),
    ("tie_theta_deg", "180.0", "180.001", "must be <= 180.0, got 180.001"),
    ("tie_radius_m", "2.0", "2.001", "must be <= 2.0, got 2.001"),
    ("tie_radius_m", "0.001", "0.0", "must be > 0.0, got 0.0"),
    ("tie_drift_db_max", "0.001", "0.0", "must be > 0.0, got 0.0"),
    ("tie_drift_db_max", "60.0", "60.001", "must be <= 60.0, got 60.001"),
    ("tie_requeues_max", "1", "0", "must be >= 1, got 0"),
    ("tie_requeues_max", "100", "101", "must be <= 100, got 101"),
    ("retakes", "2", "2.5", "must be an integer, got float 2.5"),
    ("enabled", "false", "1", "must be true or false, got integer 1"),
    ("tie_drift_db_max", "1.0", '"1 dB"', "must be a number, got string '1 dB'"),
]


def _file(tmp_path, field: str, value: str):
    path = tmp_path / "health.toml"
    path.write_text(f"{GRID}[health]\n{field} = {value}\n")
    return path


@pytest.mark.parametrize(("field", "at", "outside", "problem"), EDGES,
                         ids=[f"{f}={o}" for f, _, o, _ in EDGES])
def test_a_health_field_at_its_bound_is_accepted_and_just_outside_refused(tmp_path, field, at,
                                                                          outside, problem):
    assert rt.load_scenario(_file(tmp_path, field, at)).name == "health_edges"
    path = _file(tmp_path, field, outside)
    with pytest.raises(rt.ScenarioError) as refused:
        rt.load_scenario(path)
    assert str(refused.value) == f"{path}: health.{field}: {problem}"


def test_an_unknown_health_key_is_refused_in_one_line_through_the_entry_point(tmp_path):
    path = _file(tmp_path, "tie_every_point", "12")
    before = path.read_bytes()
    result = run_cli("validate", path)
    assert result.returncode == EXIT_BAD_INPUT, result.stderr
    assert result.stderr.startswith(f"error: {path}: health.tie_every_point: unknown field "
                                    "(did you mean 'tie_every_points'?); valid fields here: "
                                    "enabled, plausibility_margin_db")
    assert result.stderr.count("\n") == 1 and "Traceback" not in result.stderr
    assert path.read_bytes() == before


def test_the_defaults_check_plausibility_and_take_no_tie_point():
    health = rt.load_scenario("table4_8cm_20deg").health
    assert health == HealthSpec()
    assert health.plausibility and not health.ties
    off = HealthSpec(enabled=False, tie_every_points=12)
    assert not off.plausibility and not off.ties
    assert HealthSpec(tie_every_points=1).ties


@pytest.mark.parametrize("sigma_db", [0.113, 0.554])
def test_the_threshold_is_the_margin_plus_sigma_multiples(sigma_db):
    spec = HealthSpec(plausibility_sigma=6.0, plausibility_margin_db=6.0)
    assert spec.threshold_db(sigma_db) == pytest.approx(6.0 + 6.0 * sigma_db)
    # 20 dB low is caught wherever the reading model puts its spread in the shipped noise
    assert spec.threshold_db(sigma_db) < 20.0


@pytest.mark.parametrize(("below_db", "implausible"), [
    (9.0, False),  # at the threshold: still plausible
    (9.0 - 1e-6, False),  # just below
    (9.0 + 1e-6, True),  # just above
    (-30.0, False),  # far above its prediction: no dropout
])
def test_a_reading_is_implausible_only_beyond_the_threshold(below_db, implausible):
    prediction = Prediction(expected_dbm=-30.0, sigma_db=0.5, threshold_db=9.0)
    problem = prediction.problem(-30.0 - below_db)
    assert (problem is not None) == implausible
    if implausible:
        assert problem.startswith(f"implausible: {-30.0 - below_db:.2f} dBm is 9.0 dB below "
                                  "the twin's prediction -30.00 dBm (limit 9.0 dB)")


def _tie(number: int, power_dbm: float, good: bool = True, at: int = 0) -> TieRecord:
    return TieRecord(number=number, phi_deg=0.0, theta_deg=0.0, radius_m=0.08,
                     power_dbm=power_dbm, drift_db=None if number == 0 else 0.0, good=good,
                     lab_time_s=10.0 * number, records_before=at,
                     reason=None if good else "drifted")


@pytest.mark.parametrize(("drift_db", "good"), [
    (1.0, True), (1.0 - 1e-9, True), (1.0 + 1e-9, False),
    (-1.0, True), (-1.0 + 1e-9, True), (-1.0 - 1e-9, False),
])
def test_a_tie_is_good_up_to_the_drift_limit_either_way(drift_db, good):
    monitor = TieMonitor(HealthSpec(tie_every_points=4, tie_drift_db_max=1.0), [],
                         [_tie(0, -30.0)])
    verdict, drift, reason = monitor.judge(-30.0 + drift_db, None)
    assert verdict == good and drift == pytest.approx(drift_db, abs=1e-12)
    assert (reason is None) == good
    if not good:
        assert f"drifted {drift_db:+.2f} dB from the reference -30.00 dBm (limit 1 dB)" in reason


def test_a_tie_without_a_valid_reading_is_bad_and_the_first_good_one_is_the_reference():
    monitor = TieMonitor(HealthSpec(tie_every_points=4), [], [])
    assert monitor.needs_reference and monitor.due
    assert monitor.judge(None, "no signal") == (False, None, "no signal")
    assert monitor.judge(-31.0, None) == (True, None, None)


def _measured(index: int) -> PointRecord:
    return PointRecord(index=index, phi_deg=0.0, theta_deg=20.0, radius_m=0.08,
                       status="measured", power_dbm=-30.0, valid=True)


@pytest.mark.parametrize("every", [1, 3, 4])
def test_a_tie_is_due_after_exactly_every_n_settled_measurements(every):
    records = [_measured(i) for i in range(2)]
    monitor = TieMonitor(HealthSpec(tie_every_points=every), records,
                         [_tie(0, -30.0, at=0)])
    assert monitor.since_tie == 2  # rebuilt from the journal: two settled since the tie
    due = []
    for _ in range(4):
        monitor.settled()
        due.append(monitor.due)
    assert due == [2 + k + 1 >= every for k in range(4)]


def test_a_bad_tie_requeues_what_settled_since_the_last_good_one_and_counts_in_a_row():
    records = [_measured(i) for i in range(5)]
    unreachable = PointRecord(index=5, phi_deg=0.0, theta_deg=20.0, radius_m=0.08,
                              status="unreachable", reason="no IK")
    ties = [_tie(0, -30.0, at=0), _tie(1, -30.0, at=2)]
    monitor = TieMonitor(HealthSpec(tie_every_points=3), [*records, unreachable], ties)
    # the last good tie sat after two records: the three after it, not the unreachable one
    assert monitor.requeue_keys([*records, unreachable]) == ((2, "theta"), (3, "theta"),
                                                            (4, "theta"))
    assert monitor.bad_in_row == 0
    monitor.record(_tie(2, -33.0, good=False, at=6))
    monitor.record(_tie(3, -33.0, good=False, at=6))
    assert monitor.bad_in_row == 2 and monitor.since_tie == 0
    monitor.record(_tie(4, -30.0, at=6))
    assert monitor.bad_in_row == 0 and monitor.reference_dbm == -30.0
