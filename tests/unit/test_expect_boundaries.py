"""Every ``[expect]`` limit judged at its value, just inside and just outside it.

A band that holds at its edge and fails a hair beyond it is what ``check`` promises a CI job;
the judging is pure, so each edge is pinned here with the exact row a user sees in the table.
"""

from __future__ import annotations

import math

import pytest

from raptar_twin.errors import ScenarioError
from raptar_twin.scenario.expect_spec import (
    BAND_METRICS,
    BaselineTolerances,
    ExpectSpec,
    read_expect,
)
from raptar_twin.toml_table import Table

HAIR = 1e-9


def _row(rows, metric):
    (row,) = [r for r in rows if r[0] == metric]
    return row


@pytest.mark.parametrize("value, holds", [(0.95, True), (0.95 - HAIR, False),
                                          (0.95 + HAIR, True), (None, False)])
def test_coverage_floor_holds_at_its_value(value, holds):
    spec = ExpectSpec(coverage_min=0.95)
    assert _row(spec.judge({"coverage": value}), "coverage") == ("coverage", value, ">= 0.95",
                                                                 holds)
    assert bool(spec.violations({"coverage": value})) is not holds


@pytest.mark.parametrize("metric", BAND_METRICS)
@pytest.mark.parametrize("offset, holds", [(-HAIR, False), (0.0, True), (HAIR, True)])
def test_a_band_holds_from_its_low_edge(metric, offset, holds):
    spec = ExpectSpec(bands=((metric, 1.25, 2.5),))
    assert _row(spec.judge({metric: 1.25 + offset}), metric)[2:] == ("[1.25, 2.5]", holds)


@pytest.mark.parametrize("metric", BAND_METRICS)
@pytest.mark.parametrize("offset, holds", [(-HAIR, True), (0.0, True), (HAIR, False)])
def test_a_band_holds_up_to_its_high_edge(metric, offset, holds):
    spec = ExpectSpec(bands=((metric, 1.25, 2.5),))
    assert _row(spec.judge({metric: 2.5 + offset}), metric)[3] is holds


def test_a_missing_or_nan_metric_never_holds():
    spec = ExpectSpec(bands=(("mae_db", 0.0, 1.0),))
    assert _row(spec.judge({}), "mae_db") == ("mae_db", None, "[0, 1]", False)
    assert _row(spec.judge({"mae_db": math.nan}), "mae_db")[3] is False
    assert spec.violations({}) == ["mae_db None outside [0, 1]"]


@pytest.mark.parametrize("value, holds", [(0.3, True), (0.3 - HAIR, True), (0.3 + HAIR, False),
                                          (None, False)])
def test_repeat_scan_mae_holds_at_its_value(value, holds):
    assert ExpectSpec(repeat_mae_db_max=0.3).judge_repeat(value) == ("repeat_mae_db", value,
                                                                    "<= 0.3", holds)


BASE = {"mae_db": 1.0, "pearson": 0.99, "coverage": 1.0}


@pytest.mark.parametrize("offset, holds", [(-HAIR, True), (0.0, True), (HAIR, False)])
def test_baseline_power_difference_holds_at_its_value(offset, holds):
    tol = BaselineTolerances(power_diff_db_max=0.5)
    rows = tol.judge(BASE, BASE, [0.1, 0.5 + offset, 0.2])
    assert _row(rows, "baseline.power_diff_db_max") == (
        "baseline.power_diff_db_max", 0.5 + offset, "<= 0.5", holds)


@pytest.mark.parametrize("metric, field, limit", [("mae_db", "mae_drift_db_max", 0.125),
                                                  ("pearson", "pearson_drift_max", 0.0078125)])
@pytest.mark.parametrize("sign", [1.0, -1.0])  # a drift either way counts
@pytest.mark.parametrize("excess, holds", [(-1e-6, True), (0.0, True), (1e-6, False)])
def test_baseline_metric_drift_holds_at_its_value(metric, field, limit, sign, excess, holds):
    tol = BaselineTolerances(**{field: limit})
    # binary fractions, so the drift at the limit is exactly the limit
    base = {**BASE, metric: 0.5}
    now = {**BASE, metric: 0.5 + sign * (limit + excess)}
    drift_row = _row(tol.judge(base, now, []), f"baseline.{metric}_drift")
    assert drift_row[1] == pytest.approx(limit + excess, abs=1e-15)
    assert drift_row[3] is holds


def test_baseline_drift_of_a_missing_metric_never_holds():
    rows = BaselineTolerances().judge(BASE, {"coverage": 1.0}, [])
    assert _row(rows, "baseline.mae_db_drift")[1:] == (None, "<= 0.1", False)


@pytest.mark.parametrize("now, holds", [(0.75, True), (0.75 - 2 ** -20, False), (1.0, True)])
def test_baseline_coverage_drop_holds_at_its_value(now, holds):
    tol = BaselineTolerances(coverage_drop_max=0.25)
    rows = tol.judge(BASE, {**BASE, "coverage": now}, [])
    assert _row(rows, "baseline.coverage_drop")[3] is holds


def test_default_baseline_allows_no_coverage_drop_at_all():
    rows = BaselineTolerances().judge(BASE, {**BASE, "coverage": 1.0 - 2 ** -30}, [])
    assert _row(rows, "baseline.coverage_drop")[3] is False
    assert _row(BaselineTolerances().judge(BASE, BASE, []), "baseline.coverage_drop")[3] is True


# --- reading [expect]: every key lands in its own field, every range at its edges --------------
#: [expect.baseline] key: (low, high), both included.
BASELINE_RANGES = {
    "power_diff_db_max": (0.0, 60.0),
    "mae_drift_db_max": (0.0, 60.0),
    "pearson_drift_max": (0.0, 2.0),
    "coverage_drop_max": (0.0, 1.0),
}


def _expect(data: dict):
    return read_expect(Table("expect.toml", "expect", data))


@pytest.mark.parametrize("key", sorted(BASELINE_RANGES))
def test_each_baseline_tolerance_is_read_into_its_field_and_bounded(key):
    low, high = BASELINE_RANGES[key]
    defaults = BaselineTolerances()
    for value in (low, (low + high) / 2, high):
        tolerances = _expect({"baseline": {key: value}}).baseline
        assert getattr(tolerances, key) == value
        for other in BASELINE_RANGES:
            if other != key:
                assert getattr(tolerances, other) == getattr(defaults, other)
    for value in (low - 1e-9, high + 1e-9):
        with pytest.raises(ScenarioError, match=rf"expect\.baseline\.{key}"):
            _expect({"baseline": {key: value}})


@pytest.mark.parametrize("metric", BAND_METRICS)
def test_each_band_is_read_for_its_metric_and_must_be_ordered(metric):
    spec = _expect({metric: [0.5, 1.5]})
    assert spec.bands == ((metric, 0.5, 1.5),) and spec.band(metric) == (0.5, 1.5)
    assert _expect({metric: [1.0, 1.0]}).band(metric) == (1.0, 1.0)  # a point band is a band
    with pytest.raises(ScenarioError, match=rf"expect\.{metric}.*low above high"):
        _expect({metric: [1.5, 0.5]})
    with pytest.raises(ScenarioError, match=rf"expect\.{metric}"):
        _expect({metric: [0.5]})


def test_coverage_floor_and_repeat_limit_are_read_and_bounded():
    spec = _expect({"coverage_min": 1.0, "repeat_mae_db_max": 0.25})
    assert spec.coverage_min == 1.0 and spec.repeat_mae_db_max == 0.25
    assert _expect({"coverage_min": 0.0}).coverage_min == 0.0
    for data, key in (({"coverage_min": 1.0 + 1e-9}, "coverage_min"),
                      ({"coverage_min": -1e-9}, "coverage_min"),
                      ({"repeat_mae_db_max": 0.0}, "repeat_mae_db_max")):
        with pytest.raises(ScenarioError, match=rf"expect\.{key}"):
            _expect(data)
    empty = _expect({})
    assert empty.coverage_min is None and empty.repeat_mae_db_max is None and empty.bands == ()
    assert empty.baseline == BaselineTolerances()
