"""The virtual PXA's DUT output faults: a drop of a level for a while and a drift at a rate,
each beginning with the next sweep sequence, against their closed forms."""

from __future__ import annotations

import pytest

from raptar_twin.backends.pxa.injected_faults import InjectedFaults


def test_a_drop_lowers_the_output_from_the_next_sequence_for_its_duration():
    faults = InjectedFaults()
    faults.drop_dut(20.0, 25.0)
    assert faults.dut_offset_db(5.0) == 0.0  # armed, not begun: no sequence has started
    faults.sequence_started(10.0)
    for t, want in ((10.0, -20.0), (34.999, -20.0), (35.0, 0.0), (100.0, 0.0)):
        assert faults.dut_offset_db(t) == want, t


@pytest.mark.parametrize("rate", [-0.01, 0.02])
def test_a_drift_grows_linearly_from_its_first_sequence_until_switched_off(rate):
    faults = InjectedFaults()
    faults.drift_dut(rate)
    faults.sequence_started(100.0)
    faults.sequence_started(130.0)  # later sequences do not restart it
    for t in (100.0, 130.0, 400.0):
        assert faults.dut_offset_db(t) == pytest.approx(rate * (t - 100.0))
    faults.drift_dut(None)
    assert faults.dut_offset_db(500.0) == 0.0


def test_a_drop_during_a_drift_adds_to_it():
    faults = InjectedFaults()
    faults.drift_dut(-0.1)
    faults.sequence_started(0.0)
    faults.drop_dut(10.0, 5.0)
    faults.sequence_started(20.0)
    assert faults.dut_offset_db(22.0) == pytest.approx(-10.0 - 2.2)
    assert faults.dut_offset_db(30.0) == pytest.approx(-3.0)


GRID = """name = "drift_edges"
[grid]
[[grid.shells]]
radius_m = 0.08
dphi_deg = 90
theta_deg = [20]
[faults]
"""


@pytest.mark.parametrize(("line", "field", "problem"), [
    ("dut_drift_points = [2, 2]", "dut_drift_points", "end 2 must come after first 2"),
    ("dut_drift_points = [1]", "dut_drift_points", "must have 2 elements [first, end], got 1"),
    ("dut_drift_points = [4, 5]", "dut_drift_points[0]", "must be < 4, got 4"),
    ("dut_drift_points = [0, 5]", "dut_drift_points[1]", "must be <= 4, got 5"),
    ("dut_drift_points = 3", "dut_drift_points",
     "must be an array [first, end] of point indices, got integer"),
    ("dut_drift_db_per_s = -1.001", "dut_drift_db_per_s", "must be >= -1.0, got -1.001"),
    ("dut_drop_db = 0.0", "dut_drop_db", "must be > 0.0, got 0.0"),
    ("dut_drop_at = [4]", "dut_drop_at[0]", "must be < 4, got 4"),
])
def test_a_bad_dut_fault_is_refused_in_one_line(tmp_path, line, field, problem):
    import raptar_twin as rt

    path = tmp_path / "faults.toml"
    path.write_text(GRID + line + "\n")
    with pytest.raises(rt.ScenarioError) as refused:
        rt.load_scenario(path)
    assert str(refused.value) == f"{path}: faults.{field}: {problem}"


def test_the_stretch_may_last_to_the_end_of_the_scan(tmp_path):
    import raptar_twin as rt

    path = tmp_path / "faults.toml"
    path.write_text(GRID + "dut_drift_points = [0, 4]\n")
    faults = rt.load_scenario(path).faults
    assert faults.dut_drift_points == (0, 4) and faults.analyzer_faults
