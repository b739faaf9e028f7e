"""metrics.py: hand-computed examples and properties of the Table V-VII metrics."""

from __future__ import annotations

import json
import math
import random

import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st
from scipy import stats

from raptar_twin.analysis.metrics import (
    ScanMetrics,
    above_mask,
    compute_scan_metrics,
    coverage,
    error_stats,
    errors_by_index,
    peak_direction,
    pearson_rho,
    per_point_snr_db,
    repeat_scan_mae,
    resolve_reference,
    ring_breakdown,
    timing_metrics,
)
from raptar_twin.errors import ScenarioError
from raptar_twin.records import PointRecord

EXACT_DB = 1e-12  # dB: arithmetic on a handful of values is exact to float noise
RUN_JSON_KEYS = {"coverage", "mae_db", "rmse_db", "std_db", "pearson", "snr_db",
                 "max_prx_dbm", "peak_theta_deg", "peak_phi_deg", "min_abs_db",
                 "median_abs_db", "max_abs_db", "planning_median_ms", "planning_p95_ms",
                 "estimated_lab_s", "points", "measured"}


def rec(index: int, power: float | None, phi: float = 0.0, theta: float = 10.0,
        radius: float = 0.05, status: str | None = None, **kw) -> PointRecord:
    status = status or ("measured" if power is not None else "unreachable")
    return PointRecord(index=index, phi_deg=phi, theta_deg=theta, radius_m=radius,
                       status=status, power_dbm=power, valid=status == "measured",
                       reason=None if status == "measured" else "test", **kw)


def pattern_dbm(theta_deg: float) -> float:
    return -30.0 - 0.01 * theta_deg ** 2


def synthetic_scan(noise_db: float, seed: int, dphi: float = 10.0,
                   thetas=(0, 10, 20, 30, 40, 50, 60)) -> list[PointRecord]:
    rng = np.random.default_rng(seed)
    out = []
    for theta in thetas:
        for phi in np.arange(0.0, 360.0, dphi):
            power = pattern_dbm(theta) + noise_db * rng.standard_normal()
            out.append(rec(len(out), float(power), phi=float(phi), theta=float(theta),
                           dwell_s=20.0, motion_s=2.0, settle_s=0.5, acquire_s=0.1,
                           planner="RRTConnect", planning_ms=float(len(out) % 10),
                           path_length_rad=0.25, noise_floor_dbm=-70.0))
    return out


def ideal_reference(records) -> dict[tuple[float, float, float], float]:
    return {(r.phi_deg, r.theta_deg, r.radius_m): pattern_dbm(r.theta_deg) for r in records}


# -- hand-computed ---------------------------------------------------------------------------


def test_error_stats_hand_example():
    # errors 0, -1, -2, -3 dB
    s = error_stats([-30.0, -31.0, -32.0, -33.0], [-30.0] * 4)
    assert s.n == 4
    assert s.mae_db == pytest.approx(1.5, abs=EXACT_DB)
    assert s.rmse_db == pytest.approx(math.sqrt(14.0 / 4.0), abs=EXACT_DB)
    assert s.bias_db == pytest.approx(-1.5, abs=EXACT_DB)
    assert s.std_db == pytest.approx(math.sqrt(1.25), abs=EXACT_DB)
    assert (s.min_abs_db, s.median_abs_db, s.max_abs_db) == (0.0, 1.5, 3.0)
    assert s.std_abs_db == pytest.approx(math.sqrt(1.25), abs=EXACT_DB)
    assert s.pearson is None  # constant reference: rho undefined, not NaN


def test_pearson_hand_example_and_scipy_agree():
    # dx = (-1, 0, 1), dy = (-7/3, -1/3, 8/3): rho = 5 / sqrt(2 * 114/9)
    expected = 5.0 / math.sqrt(2.0 * 114.0 / 9.0)
    assert pearson_rho([1, 2, 3], [2, 4, 7]) == pytest.approx(expected, abs=EXACT_DB)
    x = np.random.default_rng(1).normal(size=50)
    y = x + np.random.default_rng(2).normal(size=50)
    assert pearson_rho(x, y) == pytest.approx(stats.pearsonr(x, y)[0], abs=1e-12)
    assert pearson_rho([1.0], [2.0]) is None
    with pytest.raises(ValueError):
        pearson_rho([1, 2], [1, 2, 3])


def test_empty_error_stats_are_none():
    s = error_stats([], [])
    assert s.n == 0 and s.mae_db is None and s.rmse_db is None and s.pearson is None


def test_coverage_counts_only_valid_expected_points():
    records = [rec(0, -30.0), rec(1, -31.0, status="invalid"), rec(2, None),
               rec(3, -33.0), rec(7, -30.0)]
    assert coverage(records, 5) == pytest.approx(2 / 5)
    assert coverage(records, [0, 3]) == 1.0
    assert coverage(records, 0) == 0.0


def test_snr_from_argument_from_records_or_none():
    records = [rec(0, -30.0, noise_floor_dbm=-70.0), rec(1, -40.0, phi=10.0,
                                                         noise_floor_dbm=-72.0)]
    assert compute_scan_metrics(records, noise_floor_dbm=-65.0).snr_db == pytest.approx(35.0)
    m = compute_scan_metrics(records)  # median of -70, -72 = -71
    assert m.noise_floor_dbm == pytest.approx(-71.0) and m.snr_db == pytest.approx(41.0)
    assert compute_scan_metrics([rec(0, -30.0)]).snr_db is None
    assert per_point_snr_db(records) == {0: 40.0, 1: 32.0}
    assert per_point_snr_db(records, -80.0) == {0: 50.0, 1: 40.0}


def test_peak_direction_ties_go_to_lowest_index_regardless_of_order():
    records = [rec(5, -30.0, phi=50.0, theta=20.0), rec(2, -30.0, phi=20.0, theta=10.0),
               rec(1, -35.0), rec(3, -20.0, status="invalid")]
    assert peak_direction(records) == (-30.0, 20.0, 10.0)
    assert peak_direction(list(reversed(records))) == (-30.0, 20.0, 10.0)
    assert peak_direction([rec(0, None)]) is None


def test_reference_by_index_and_by_key_agree_and_keys_are_normalized():
    records = [rec(0, -30.0, phi=0.0), rec(1, -31.0, phi=350.0), rec(2, -32.0, phi=20.0)]
    by_index = {0: -30.5, 1: -30.0}
    by_key = {(360.0, 10.0000001, 0.05): -30.5, (-10.0, 10.0, 0.05): -30.0}
    assert resolve_reference(records, by_index) == resolve_reference(records, by_key) == \
        {0: -30.5, 1: -30.0}
    m = compute_scan_metrics(records, by_key)
    assert m.compared == 2 and m.reference_missing == 1
    assert m.mae_db == pytest.approx(0.75, abs=EXACT_DB)
    assert errors_by_index(records, by_index) == {0: 0.5, 1: -1.0}
    with pytest.raises(TypeError):
        resolve_reference(records, {"a": 1.0})


def test_synthetic_scan_against_ideal_reference():
    noise_db = 0.5
    records = synthetic_scan(noise_db, seed=3)
    m = compute_scan_metrics(records, ideal_reference(records), expected=len(records))
    n = len(records)
    assert (m.points, m.measured, m.coverage, m.compared) == (n, n, 1.0, n)
    # Gaussian noise: E|e| = sigma*sqrt(2/pi), E e^2 = sigma^2; 252 samples -> ~8 % spread
    assert m.mae_db == pytest.approx(noise_db * math.sqrt(2 / math.pi), rel=0.15)
    assert m.rmse_db == pytest.approx(noise_db, rel=0.15)
    assert m.pearson > 0.99
    assert m.peak_theta_deg == 0.0 and m.reference_peak_theta_deg == 0.0
    assert m.snr_db == pytest.approx(m.max_prx_dbm + 70.0)
    assert m.rmse_db ** 2 == pytest.approx(m.errors.bias_db ** 2 + m.std_db ** 2, rel=1e-9)


def test_ring_breakdown_counts_and_errors():
    records = [rec(0, -30.0, phi=0.0, theta=0.0), rec(1, -31.0, phi=90.0, theta=0.0),
               rec(2, None, phi=0.0, theta=20.0), rec(3, -40.0, phi=90.0, theta=20.0),
               rec(4, -50.0, phi=0.0, theta=20.0, radius=0.08)]
    ref = {0: -30.0, 1: -30.0, 3: -42.0, 4: -50.0}
    rings = ring_breakdown(records, ref)
    assert [(r.radius_m, r.theta_deg, r.points, r.measured) for r in rings] == [
        (0.05, 0.0, 2, 2), (0.05, 20.0, 2, 1), (0.08, 20.0, 1, 1)]
    assert rings[0].errors.mae_db == pytest.approx(0.5)
    assert rings[0].max_prx_dbm == -30.0 and rings[0].mean_prx_dbm == pytest.approx(-30.5)
    assert rings[1].coverage == 0.5 and rings[1].errors.mae_db == pytest.approx(2.0)
    assert rings[2].errors.mae_db == 0.0


def test_timing_metrics():
    records = [rec(i, -30.0, phi=10.0 * i, motion_s=2.0, settle_s=0.5, dwell_s=20.0,
                   acquire_s=0.5, planner="RRTConnect", planning_ms=float(i),
                   lab_time_s=23.0 * (i + 1), home_fallback=(i == 3)) for i in range(5)]
    records.append(rec(5, None, planner="RRTConnect", planning_ms=100.0))
    t = timing_metrics(records)
    assert t.estimated_lab_s == pytest.approx(5 * 23.0)
    assert t.lab_timeline_s == 115.0
    assert t.dwell_s_per_point == 20.0  # over acquired points only
    assert t.planning_median_ms == pytest.approx(2.5)
    assert t.planning_p95_ms == pytest.approx(np.percentile([0, 1, 2, 3, 4, 100], 95))
    assert t.home_fallbacks == 1


def test_repeat_scan_mae_hand_example():
    a = [rec(0, -30.0), rec(1, -31.0, phi=10.0), rec(2, -32.0, phi=20.0),
         rec(3, None, phi=30.0)]
    b = [rec(0, -30.2), rec(1, -30.6, phi=10.0), rec(2, -32.0, phi=20.0, status="invalid"),
         rec(3, -33.0, phi=30.0)]
    cmp = repeat_scan_mae(a, b)
    assert cmp.points_compared == 2
    assert cmp.mae_db == pytest.approx(0.3, abs=EXACT_DB)
    assert cmp.max_abs_db == pytest.approx(0.4, abs=EXACT_DB)
    assert set(cmp.to_json_dict()) >= {"mae_db", "points_compared"}


def test_repeat_scan_of_different_grids_is_refused():
    with pytest.raises(ScenarioError) as exc:
        repeat_scan_mae([rec(0, -30.0)], [rec(0, -30.0, phi=15.0)], label_b="runs/b")
    assert exc.value.file == "runs/b" and exc.value.field == "index 0"


def test_two_noise_seeds_repeat_mae_matches_noise_level():
    noise_db = 0.2
    a, b = synthetic_scan(noise_db, seed=1), synthetic_scan(noise_db, seed=2)
    cmp = repeat_scan_mae(a, b)
    # difference of two N(0, s^2) -> N(0, 2 s^2): E|d| = 2 s / sqrt(pi)
    assert cmp.points_compared == len(a)
    assert cmp.mae_db == pytest.approx(2 * noise_db / math.sqrt(math.pi), rel=0.15)


def test_to_json_dict_has_run_keys_and_is_strict_json_without_reference():
    m = compute_scan_metrics([rec(0, -30.0), rec(1, None, phi=10.0)])
    d = m.to_json_dict()
    assert RUN_JSON_KEYS <= set(d)
    assert d["mae_db"] is None and d["pearson"] is None and d["coverage"] == 0.5
    json.dumps(d, allow_nan=False)
    m = compute_scan_metrics(synthetic_scan(0.3, 0), ideal_reference(synthetic_scan(0.3, 0)))
    d = json.loads(json.dumps(m.to_json_dict(), allow_nan=False))
    assert d["mae_db"] == m.mae_db and len(d["rings"]) == 7
    assert isinstance(m, ScanMetrics)


def test_duplicate_index_last_record_wins_in_metrics():
    records = [rec(0, -10.0), rec(0, -30.0)]
    m = compute_scan_metrics(records, {0: -30.0})
    assert m.measured == 1 and m.mae_db == 0.0 and m.max_prx_dbm == -30.0


# -- properties ------------------------------------------------------------------------------

powers = st.floats(-120.0, 10.0, allow_nan=False, allow_subnormal=False)
pairs = st.lists(st.tuples(powers, powers), min_size=1, max_size=40)


@settings(max_examples=80, deadline=None)
@given(pairs)
def test_mae_le_rmse_le_max_and_rmse_decomposes(data):
    m, r = zip(*data)
    s = error_stats(m, r)
    tol = 1e-9 * (1 + s.max_abs_db)
    assert s.min_abs_db <= s.median_abs_db + tol
    assert s.mae_db <= s.rmse_db + tol
    assert s.rmse_db <= s.max_abs_db + tol
    assert s.rmse_db ** 2 == pytest.approx(s.bias_db ** 2 + s.std_db ** 2, rel=1e-6,
                                           abs=1e-9)


@settings(max_examples=50, deadline=None)
@given(st.lists(powers, min_size=1, max_size=40))
def test_identical_sets_have_zero_error_and_unit_rho(values):
    s = error_stats(values, values)
    assert s.mae_db == 0.0 and s.rmse_db == 0.0 and s.max_abs_db == 0.0
    if max(values) - min(values) > 1e-9:  # rho is undefined (None) for a flat set
        assert s.pearson == pytest.approx(1.0, abs=1e-9)
    records = [rec(i, v, phi=float(i)) for i, v in enumerate(values)]
    assert repeat_scan_mae(records, records).mae_db == 0.0


@settings(max_examples=60, deadline=None)
@given(st.lists(powers, min_size=2, max_size=40), st.floats(0.1, 10.0),
       st.floats(-50.0, 50.0), st.booleans())
def test_rho_of_linear_transform_is_plus_minus_one(values, scale, offset, negate):
    x = np.asarray(values)
    assume(np.ptp(x) > 1e-3)  # a numerically constant series has no correlation
    a = -scale if negate else scale
    assert pearson_rho(x, a * x + offset) == pytest.approx(-1.0 if negate else 1.0, abs=1e-9)


@settings(max_examples=30, deadline=None)
@given(st.lists(powers, min_size=1, max_size=30), st.integers(0, 2 ** 32 - 1))
def test_metrics_are_invariant_to_record_order(values, seed):
    records = [rec(i, v, phi=float(10 * (i % 36)), theta=float(10 * (i // 36)),
                   noise_floor_dbm=-70.0, planner="p", planning_ms=float(i))
               for i, v in enumerate(values)]
    records.append(rec(len(values), None, phi=5.0))
    ref = {i: v + 0.5 * math.sin(i) for i, v in enumerate(values)}
    shuffled = records[:]
    random.Random(seed).shuffle(shuffled)
    a = compute_scan_metrics(records, ref).to_json_dict()
    b = compute_scan_metrics(shuffled, ref).to_json_dict()
    assert a == b


# -- decisions pinned down by mutation testing (metrics.py) ---------------------------------


def timed(index: int, power: float | None, *, planning_ms: float, **kw) -> PointRecord:
    return rec(index, power, motion_s=2.0, settle_s=0.5, dwell_s=20.0, acquire_s=0.5,
               planner="RRTConnect", planning_ms=planning_ms, **kw)


def peak_scan() -> list[PointRecord]:
    """Measured peak at (phi 120, theta 30); reference peak at (phi 240, theta 60)."""
    return [timed(0, -40.0, phi=0.0, theta=10.0, noise_floor_dbm=-70.0, planning_ms=10.0),
            timed(1, -20.0, phi=120.0, theta=30.0, noise_floor_dbm=-72.0, planning_ms=30.0),
            timed(2, -21.0, phi=240.0, theta=60.0, noise_floor_dbm=-74.0, planning_ms=20.0),
            timed(3, -50.0, phi=0.0, theta=90.0, planning_ms=40.0)]


PEAK_REFERENCE = {0: -41.0, 1: -22.0, 2: -18.0}  # index 3 has no reference value


def test_scan_metrics_with_an_explicit_iterable_of_expected_indices():
    records = [rec(0, -30.0), rec(1, -31.0, phi=10.0), rec(2, -32.0, phi=20.0),
               rec(3, None, phi=30.0)]
    for expected in ([0, 1, 5], (i for i in (0, 1, 5)), np.array([0, 1, 5])):
        m = compute_scan_metrics(records, expected=expected)
        assert m.points == 3
        assert m.measured == 3
        assert m.coverage == pytest.approx(2 / 3)


def test_scan_metrics_report_peak_phi_and_theta_of_measured_and_reference_peaks():
    m = compute_scan_metrics(peak_scan(), PEAK_REFERENCE)
    assert (m.max_prx_dbm, m.peak_phi_deg, m.peak_theta_deg) == (-20.0, 120.0, 30.0)
    assert (m.reference_peak_phi_deg, m.reference_peak_theta_deg) == (240.0, 60.0)


def test_scan_metrics_without_any_valid_point_have_no_peak():
    m = compute_scan_metrics([rec(0, None), rec(1, None, phi=10.0)], {0: -30.0, 1: -31.0})
    assert m.measured == 0 and m.coverage == 0.0
    assert m.max_prx_dbm is None and m.peak_phi_deg is None and m.peak_theta_deg is None
    assert m.reference_peak_phi_deg is None and m.reference_peak_theta_deg is None
    assert m.snr_db is None


def test_peak_direction_skips_points_the_reference_lacks_and_keeps_looking():
    records = [rec(0, -10.0, phi=0.0, theta=10.0), rec(1, -30.0, phi=90.0, theta=20.0),
               rec(2, -40.0, phi=180.0, theta=40.0)]
    # index 0 (the measured peak) has no reference value; the reference peak is index 2
    assert peak_direction(records, {1: -25.0, 2: -15.0}) == (-15.0, 180.0, 40.0)
    m = compute_scan_metrics(records, {1: -25.0, 2: -15.0})
    assert (m.reference_peak_phi_deg, m.reference_peak_theta_deg) == (180.0, 40.0)
    assert (m.peak_phi_deg, m.peak_theta_deg) == (0.0, 10.0)


def repeat_runs() -> tuple[list[PointRecord], list[PointRecord]]:
    a = [rec(0, -29.0, phi=0.0), rec(1, -30.0, phi=10.0), rec(2, -31.0, phi=20.0),
         rec(3, -33.0, phi=30.0)]
    b = [rec(1, -30.5, phi=10.0), rec(2, -30.0, phi=20.0), rec(3, -33.0, phi=30.0),
         rec(4, -40.0, phi=40.0)]
    return a, b


def test_repeat_scan_compares_only_the_points_common_to_both_runs():
    a, b = repeat_runs()
    cmp = repeat_scan_mae(a, b)
    # common indices 1, 2, 3: differences a - b = 0.5, -1.0, 0.0
    assert cmp.points_compared == 3
    assert cmp.mae_db == pytest.approx(0.5, abs=EXACT_DB)
    assert cmp.rmse_db == pytest.approx(math.sqrt(1.25 / 3), abs=EXACT_DB)
    assert cmp.max_abs_db == pytest.approx(1.0, abs=EXACT_DB)
    # da = (4, 1, -5)/3, db = (4, 7, -11)/6 -> rho = 13 / sqrt(217)
    assert cmp.pearson == pytest.approx(13 / math.sqrt(217), abs=1e-12)
    assert cmp.pearson == pytest.approx(stats.pearsonr([-30, -31, -33], [-30.5, -30, -33])[0])
    assert repeat_scan_mae(b, a).points_compared == 3


def test_repeat_comparison_json_dict_key_by_key():
    a, b = repeat_runs()
    d = repeat_scan_mae(a, b).to_json_dict()
    assert d == pytest.approx({"mae_db": 0.5, "points_compared": 3,
                               "rmse_db": math.sqrt(1.25 / 3), "max_abs_db": 1.0,
                               "pearson": 13 / math.sqrt(217)}, abs=1e-12)
    assert type(d["points_compared"]) is int


def test_repeat_scan_error_names_the_default_run_labels():
    with pytest.raises(ScenarioError) as exc:
        repeat_scan_mae([rec(0, -30.0)], [rec(0, -30.0, phi=15.0)])
    assert (exc.value.file, exc.value.field) == ("run B", "index 0")
    assert exc.value.problem == ("point (phi, theta, r) = (15.0, 10.0, 0.05) differs from "
                                 "run A's (0.0, 10.0, 0.05); the runs do not share a grid")


def timing_records() -> list[PointRecord]:
    return [
        rec(0, -30.0, motion_s=2.0, settle_s=0.5, dwell_s=20.0, acquire_s=0.5,
            planner="RRTConnect", planning_ms=10.0, path_length_rad=0.5, lab_time_s=23.0),
        rec(1, -20.0, status="invalid", phi=10.0, motion_s=1.0, settle_s=0.25, dwell_s=10.0,
            acquire_s=0.25, planner="RRTConnect", planning_ms=30.0, path_length_rad=0.25,
            lab_time_s=40.0, home_fallback=True),
        rec(2, None, phi=20.0, lab_time_s=12.0),  # unreachable, never planned
        rec(3, None, status="fault", phi=30.0, motion_s=0.5, planner="RRTConnect",
            planning_ms=20.0, path_length_rad=0.75, lab_time_s=30.0),
    ]


def test_timing_metrics_totals_and_per_point_values_by_hand():
    t = timing_metrics(timing_records())
    assert (t.motion_s_total, t.settle_s_total, t.dwell_s_total, t.acquire_s_total) == (
        3.5, 0.75, 30.0, 0.75)
    assert t.estimated_lab_s == 35.0
    assert t.lab_timeline_s == 40.0
    assert t.lab_s_per_point == 35.0 / 4  # over all 4 records
    assert t.dwell_s_per_point == 15.0  # measured + invalid were acquired: (20 + 10) / 2
    assert t.planning_median_ms == 20.0  # planned: 10, 30, 20
    assert t.planning_p95_ms == pytest.approx(29.0)  # 20 + 0.9 * (30 - 20)
    assert t.path_length_rad_mean == pytest.approx(0.5)  # (0.5 + 0.25 + 0.75) / 3
    assert t.home_fallbacks == 1


def test_timing_metrics_json_dict_key_by_key():
    d = timing_metrics(timing_records()).to_json_dict()
    assert d == pytest.approx({
        "estimated_lab_s": 35.0, "lab_timeline_s": 40.0, "motion_s_total": 3.5,
        "settle_s_total": 0.75, "dwell_s_total": 30.0, "acquire_s_total": 0.75,
        "dwell_s_per_point": 15.0, "lab_s_per_point": 8.75, "planning_median_ms": 20.0,
        "planning_p95_ms": 29.0, "path_length_rad_mean": 0.5, "home_fallbacks": 1})
    assert type(d["home_fallbacks"]) is int
    assert type(d["estimated_lab_s"]) is float


def test_timing_metrics_of_nothing_acquired_or_planned():
    t = timing_metrics([rec(0, None, lab_time_s=5.0, motion_s=1.0)])
    assert t.dwell_s_per_point is None
    assert t.planning_median_ms is None and t.planning_p95_ms is None
    assert t.path_length_rad_mean is None
    assert t.lab_s_per_point == 1.0 and t.lab_timeline_s == 5.0
    empty = timing_metrics([])
    assert empty.lab_timeline_s == 0.0 and empty.estimated_lab_s == 0
    assert empty.lab_s_per_point is None and empty.dwell_s_per_point is None
    assert empty.home_fallbacks == 0


def test_pearson_of_an_all_zero_series_is_none():
    assert pearson_rho([0.0, 0.0, 0.0], [1.0, 2.0, 4.0]) is None
    assert pearson_rho([1.0, 2.0, 4.0], [0.0, 0.0, 0.0]) is None


def test_pearson_of_a_series_constant_up_to_float_noise_is_none():
    flat = [-30.0, -30.0 + 1e-12, -30.0]  # relative spread ~3e-14: noise, not signal
    assert pearson_rho(flat, [1.0, 2.0, 4.0]) is None
    assert pearson_rho([1.0, 2.0, 4.0], flat) is None


def test_pearson_of_tiny_scale_data_is_computed():
    # linear powers in W of weak signals (-100 dBm = 1e-13 W): perfectly correlated
    tiny = [1e-13, 2e-13, 4e-13]
    assert pearson_rho(tiny, [2e-13, 4e-13, 8e-13]) == pytest.approx(1.0, abs=1e-12)
    assert pearson_rho([1.0, 2.0, 4.0], tiny) == pytest.approx(1.0, abs=1e-12)
    # values around 1e-6 varying by 1e-9
    x = [1e-6, 1e-6 + 1e-9, 1e-6 + 3e-9, 1e-6 + 2e-9]
    y = [5e-7, 5e-7 + 2e-9, 5e-7 + 1e-9, 5e-7 + 4e-9]
    assert pearson_rho(x, y) == pytest.approx(stats.pearsonr(x, y)[0], abs=1e-6)
    # dx = (-1.5, -0.5, 1.5, 0.5) nW, dy = (-1.75, 0.25, -0.75, 2.25) nW:
    # rho = 2.5 / sqrt(5 * 8.75) = 1 / sqrt(7)
    assert pearson_rho(x, y) == pytest.approx(1 / math.sqrt(7), abs=1e-9)


def test_pearson_is_clamped_to_plus_minus_one_despite_rounding():
    # a linear relation for which the raw floating-point quotient rounds past +-1
    x = [-7.0, -12.7, -6.2, 0.4]
    up = [4.3 * v - 46.6 for v in x]
    down = [-4.3 * v - 46.6 for v in x]
    assert 1.0 - 1e-12 <= pearson_rho(x, up) <= 1.0
    assert -1.0 <= pearson_rho(x, down) <= -1.0 + 1e-12


def test_length_mismatch_messages():
    with pytest.raises(ValueError, match=r"^pearson_rho: length mismatch 2 vs 3$"):
        pearson_rho([1, 2], [1, 2, 3])
    with pytest.raises(ValueError, match=r"^error_stats: length mismatch 3 vs 2$"):
        error_stats([1, 2, 3], [1, 2])


@pytest.mark.parametrize("key", ["abc", (0.0, 10.0), 1.5])
def test_reference_keys_other_than_index_or_coordinate_triple_are_refused(key):
    with pytest.raises(TypeError, match=r"^reference keys must be point indices \(int\) or "
                                        r"\(phi_deg, theta_deg, radius_m\) tuples, got "):
        resolve_reference([rec(0, -30.0)], {key: -30.0})


def test_ring_without_valid_point_has_no_mean_or_max():
    rings = ring_breakdown([rec(0, None, theta=10.0), rec(1, -30.0, theta=20.0)])
    assert (rings[0].theta_deg, rings[0].measured) == (10.0, 0)
    assert rings[0].mean_prx_dbm is None and rings[0].max_prx_dbm is None
    assert rings[0].coverage == 0.0


def test_ring_metrics_json_dict_key_by_key():
    records = [rec(0, -30.0, phi=0.0), rec(1, -31.0, phi=90.0), rec(2, -33.0, phi=180.0),
               rec(3, None, phi=270.0), rec(4, None, theta=40.0)]
    ref = {0: -30.5, 1: -30.0, 2: -33.0}
    ring10, ring40 = ring_breakdown(records, ref)
    assert ring10.to_json_dict() == pytest.approx({
        "radius_m": 0.05, "theta_deg": 10.0, "points": 4, "measured": 3, "coverage": 0.75,
        "mean_prx_dbm": -94.0 / 3, "max_prx_dbm": -30.0, "compared": 3, "mae_db": 0.5,
        "rmse_db": math.sqrt(1.25 / 3), "max_abs_db": 1.0,
        "pearson": 13 / math.sqrt(217)}, abs=1e-12)
    assert ring40.to_json_dict() == {
        "radius_m": 0.05, "theta_deg": 40.0, "points": 1, "measured": 0, "coverage": 0.0,
        "mean_prx_dbm": None, "max_prx_dbm": None, "compared": 0, "mae_db": None,
        "rmse_db": None, "max_abs_db": None, "pearson": None}


def test_scan_metrics_json_dict_key_by_key():
    m = compute_scan_metrics(peak_scan(), PEAK_REFERENCE, expected=5)
    d = m.to_json_dict()
    timing = d.pop("timing")
    rings = d.pop("rings")
    assert d.pop("above_mask") is None  # no dynamic range asked for
    # errors e = m - ref over indices 0..2: +1, +2, -3
    # rho(m, ref): dm = (-13, 7, 6), dr = (-14, 5, 9) -> 271 / sqrt(254 * 302)
    assert d == pytest.approx({
        "points": 5, "measured": 4, "coverage": 0.8, "compared": 3, "reference_missing": 1,
        "mae_db": 2.0, "rmse_db": math.sqrt(14 / 3), "std_db": math.sqrt(14 / 3),
        "bias_db": 0.0, "pearson": 271 / math.sqrt(254 * 302), "snr_db": 52.0,
        "noise_floor_dbm": -72.0, "max_prx_dbm": -20.0, "peak_theta_deg": 30.0,
        "peak_phi_deg": 120.0, "reference_peak_theta_deg": 60.0,
        "reference_peak_phi_deg": 240.0, "min_abs_db": 1.0, "median_abs_db": 2.0,
        "std_abs_db": math.sqrt(2 / 3), "max_abs_db": 3.0, "planning_median_ms": 25.0,
        "planning_p95_ms": 38.5, "estimated_lab_s": 92.0}, abs=1e-12)
    assert timing == pytest.approx({
        "estimated_lab_s": 92.0, "lab_timeline_s": 0.0, "motion_s_total": 8.0,
        "settle_s_total": 2.0, "dwell_s_total": 80.0, "acquire_s_total": 2.0,
        "dwell_s_per_point": 20.0, "lab_s_per_point": 23.0, "planning_median_ms": 25.0,
        "planning_p95_ms": 38.5, "path_length_rad_mean": 0.0, "home_fallbacks": 0})
    assert [(r["theta_deg"], r["compared"], r["mae_db"], r["max_prx_dbm"]) for r in rings] == [
        (10.0, 1, 1.0, -40.0), (30.0, 1, 2.0, -20.0), (60.0, 1, 3.0, -21.0),
        (90.0, 0, None, -50.0)]
    json.dumps(m.to_json_dict(), allow_nan=False)


def test_json_dicts_turn_non_finite_values_into_none():
    from raptar_twin.analysis.metrics import ErrorStats, RepeatComparison, RingMetrics

    nan, inf = math.nan, math.inf
    errors = ErrorStats(2, nan, inf, -inf, nan, nan, nan, nan, nan, inf)
    ring = RingMetrics(radius_m=0.05, theta_deg=10.0, points=2, measured=2, coverage=1.0,
                       mean_prx_dbm=nan, max_prx_dbm=inf, errors=errors)
    d = ring.to_json_dict()
    for key in ("mean_prx_dbm", "max_prx_dbm", "mae_db", "rmse_db", "max_abs_db", "pearson"):
        assert d[key] is None, key
    cmp = RepeatComparison(points_compared=2, mae_db=nan, rmse_db=inf, max_abs_db=inf,
                           pearson=nan)
    assert cmp.to_json_dict() == {"mae_db": None, "points_compared": 2, "rmse_db": None,
                                  "max_abs_db": None, "pearson": None}


def test_rho_of_tiny_but_varying_series_does_not_underflow():
    """va * vb would underflow to 0 here (each ~1e-170); rho is still exactly defined."""
    x = [1e-160, 2e-160, 4e-160]
    with np.errstate(divide="raise", invalid="raise"):
        assert pearson_rho(x, x) == pytest.approx(1.0, abs=1e-12)
        assert pearson_rho(x, [-v for v in x]) == pytest.approx(-1.0, abs=1e-12)


def test_the_dynamic_range_mask_keeps_the_points_near_their_spheres_reference_peak():
    # peak_scan's reference peak is -18 dBm (index 2); 10 dB keeps -22 (index 1) and -18, not
    # -41 (index 0): errors +2 and -3 (index 3 has no reference at all).
    m = compute_scan_metrics(peak_scan(), PEAK_REFERENCE, expected=5, dynamic_range_db=10.0)
    assert m.errors.n == 3 and m.mae_db == pytest.approx(2.0)  # the headline: every point
    assert m.masked_errors.n == 2
    assert m.masked_errors.mae_db == pytest.approx(2.5)
    assert m.masked_errors.rmse_db == pytest.approx(math.sqrt(6.5))
    assert m.masked_errors.max_abs_db == pytest.approx(3.0)
    assert m.to_json_dict()["above_mask"] == pytest.approx({
        "dynamic_range_db": 10.0, "compared": 2, "mae_db": 2.5, "rmse_db": math.sqrt(6.5),
        "bias_db": -0.5, "std_db": 2.5, "pearson": -1.0, "min_abs_db": 2.0,
        "median_abs_db": 2.5, "std_abs_db": 0.5, "max_abs_db": 3.0})
    # Each sphere against its own peak: the far shell 20 dB weaker keeps its points.
    near = [rec(0, -30.0), rec(1, -45.0, phi=90.0)]
    far = [rec(2, -50.0, radius=0.5), rec(3, -65.0, phi=90.0, radius=0.5)]
    ref = {0: -30.0, 1: -44.0, 2: -50.0, 3: -66.0}
    assert above_mask(near + far, ref, 15.0) == {0, 1, 2}
    assert above_mask(near + far, ref, 16.0) == {0, 1, 2, 3}
    assert above_mask(near + far, {}, 15.0) == frozenset()
