"""Every ``[faults]`` and ``[recovery]`` limit at, just inside and just outside its value.

The ranges are the ones docs/lab-day.md states ("Fault and recovery limits"); each key is read
through the section reader and must land in its own field, so a reader that drops or swaps a
key fails here too.
"""

from __future__ import annotations

import pytest

from raptar_twin.errors import ScenarioError
from raptar_twin.scenario.faults_spec import FaultSpec, RecoverySpec, read_faults, read_recovery
from raptar_twin.toml_table import Table

POINTS = 10
# key: (low, high, low included, high included, integer)
FAULT_NUMBERS = {
    "reflex_probability": (0.0, 0.5, True, True, False),
    "reflex_recovery_s": (0.0, 600.0, True, True, False),
    "analyzer_stall_s": (0.0, 60.0, False, True, False),
    "dut_off_s": (0.0, 3600.0, False, True, False),
    "dut_drop_db": (0.0, 100.0, False, True, False),
    "dut_drop_s": (0.0, 3600.0, False, True, False),
    "dut_drift_db_per_s": (-1.0, 1.0, True, True, False),
}
RECOVERY_NUMBERS = {
    "point_attempts": (1, 10, True, True, True),
    "reacquire_invalid": (0, 10, True, True, True),
    "reacquire_wait_s": (0.0, 3600.0, True, True, False),
}
POINT_LISTS = ("reflex_at", "lost_link_at", "analyzer_stall_at", "garbled_trace_at", "dut_off_at",
               "dut_drop_at")


def _read(section: str, data: dict):
    table = Table("limits.toml", section, data)
    return read_faults(table, POINTS) if section == "faults" else read_recovery(table)


def _edges(low, high, low_in, high_in, integer):
    step = 1 if integer else 1e-9 * max(1.0, abs(high - low))
    inside = [v for v, ok in ((low, low_in), (high, high_in)) if ok]
    inside += [low + step, high - step]
    outside = [low - step, high + step] + [v for v, ok in ((low, low_in), (high, high_in)) if not ok]
    return inside, outside


CASES = [("faults", k, v) for k, v in FAULT_NUMBERS.items()] + \
        [("recovery", k, v) for k, v in RECOVERY_NUMBERS.items()]


@pytest.mark.parametrize(("section", "key", "limits"), CASES, ids=[c[1] for c in CASES])
def test_each_number_is_kept_inside_and_refused_outside_its_range(section, key, limits):
    inside, outside = _edges(*limits)
    for value in inside:
        spec = _read(section, {key: value})
        assert getattr(spec, key) == pytest.approx(value), (key, value)
        others = FaultSpec() if section == "faults" else RecoverySpec()
        for name in type(spec).__dataclass_fields__:  # nothing else moved
            if name != key:
                assert getattr(spec, name) == getattr(others, name), (key, name)
    for value in outside:
        with pytest.raises(ScenarioError, match=rf"{section}\.{key}"):
            _read(section, {key: value})


@pytest.mark.parametrize("key", [k for k, v in RECOVERY_NUMBERS.items() if v[4]])
def test_integer_limits_refuse_fractions(key):
    low, high = RECOVERY_NUMBERS[key][:2]
    with pytest.raises(ScenarioError, match=rf"recovery\.{key}"):
        _read("recovery", {key: (low + high) / 2 + 0.5})


@pytest.mark.parametrize("key", POINT_LISTS)
def test_point_lists_hold_grid_indices_once_each(key):
    spec = _read("faults", {key: [0, POINTS - 1]})
    assert getattr(spec, key) == (0, POINTS - 1)
    for bad, words in (([POINTS], "faults." + key), ([-1], "faults." + key), ([2, 2], key),
                       (3, "must be an array"), ([1.5], key)):
        with pytest.raises(ScenarioError, match=words):
            _read("faults", {key: bad})


def test_the_drift_stretch_is_first_before_end_and_may_end_past_the_last_point():
    assert _read("faults", {"dut_drift_points": [0, POINTS]}).dut_drift_points == (0, POINTS)
    assert _read("faults", {"dut_drift_points": [3, 4]}).dut_drift_points == (3, 4)
    for bad in ([4, 4], [5, 4], [POINTS, POINTS + 1], [0, POINTS + 1], [1], [1, 2, 3], "0-3"):
        with pytest.raises(ScenarioError, match="dut_drift_points"):
            _read("faults", {"dut_drift_points": bad})


def test_unknown_keys_are_refused_with_the_valid_ones():
    with pytest.raises(ScenarioError, match=r"faults\.reflex_prob.*unknown field"):
        _read("faults", {"reflex_prob": 0.1})
    with pytest.raises(ScenarioError, match=r"recovery\.attempts.*unknown field"):
        _read("recovery", {"attempts": 2})
    assert _read("faults", {}) == FaultSpec() and _read("recovery", {}) == RecoverySpec()
