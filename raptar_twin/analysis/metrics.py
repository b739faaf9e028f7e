"""Scan metrics (paper Tables V-VII): pure functions over journal records and a reference.

Conventions (documented once, used everywhere):
- Records are reduced to the effective record per index first (last wins, see journal.py),
  among the co-polar (``"theta"``) records: a dual-polarization scan's headline metrics are
  co-polar; its e_phi readings are summarized by ``analysis.polarization``. Timing counts
  every measurement.
- Only records with ``status == "measured"`` (``valid``) enter power statistics.
- error_db = measured power_dbm - reference power_dbm, per point, in dB (power domain in dB).
  ``mae_db = mean|e|``, ``rmse_db = sqrt(mean e^2)``, ``std_db`` = population std of e
  (ddof = 0, so rmse^2 = bias^2 + std^2), ``pearson`` = Pearson rho of measured vs reference dB
  values (None with fewer than 2 points or zero variance).
- SNR: ``snr_db = max_prx_dbm - noise_floor_dbm``. The noise floor is the argument if given,
  else the median of the records' ``noise_floor_dbm`` (analyzer estimates), else SNR is None.
  :func:`per_point_snr_db` gives the per-point variant (power_dbm - noise floor).
- Peak direction: (phi, theta) of the maximum valid measured power; ties go to the lowest
  index so the result does not depend on record order.
- Dynamic-range mask: with ``dynamic_range_db`` the error statistics are given a second time
  over the points whose reference lies within that many dB of its sphere's reference peak
  (``above_mask``): a point in a null of the pattern reads the noise floor, whatever the
  reference says, and its error measures the analyzer's floor, not the pattern. The
  all-points statistics stay the headline (they are what the paper's Table VI compares).
- Coverage: distinct valid measured expected indices / number of expected indices.

Reference: a mapping keyed either by point index (int) or by (phi_deg, theta_deg, radius_m)
tuples (rounded with journal.point_key on lookup, so callers need not pre-round), e.g. the
result of journal.load_reference_csv. Measured points without a reference value are counted
in ``reference_missing`` and left out of error statistics.

numpy/scipy only; no MuJoCo, no instruments.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from raptar_twin.errors import ScenarioError
from raptar_twin.records import (
    POLARIZATIONS,
    PointRecord,
    latest_by_index,
    latest_by_key,
    point_key,
)

Reference = Mapping[int, float] | Mapping[tuple[float, float, float], float]

#: Relative variance below which a series counts as constant (rho undefined).
_CONSTANT_REL_VAR = 1e-24


def _opt(value: float | None) -> float | None:
    """float or None, never NaN (JSON-safe)."""
    if value is None:
        return None
    value = float(value)
    return value if math.isfinite(value) else None


# --------------------------------------------------------------------------------------------
# Reference matching


def resolve_reference(records: Iterable[PointRecord],
                      reference: Reference | None) -> dict[int, float]:
    """Map each effective record's index to its reference power (only where one exists)."""
    if not reference:
        return {}
    latest = latest_by_index(records)
    first_key = next(iter(reference))
    if isinstance(first_key, (int, np.integer)) and not isinstance(first_key, bool):
        return {i: float(reference[i]) for i in latest if i in reference}  # type: ignore[index]
    if not (isinstance(first_key, tuple) and len(first_key) == 3):
        raise TypeError("reference keys must be point indices (int) or "
                        f"(phi_deg, theta_deg, radius_m) tuples, got {first_key!r}")
    by_key = {point_key(*k): float(v) for k, v in reference.items()}  # type: ignore[misc]
    out: dict[int, float] = {}
    for i, r in latest.items():
        value = by_key.get(r.key)
        if value is not None:
            out[i] = value
    return out


def _valid_sorted(records: Iterable[PointRecord]) -> list[PointRecord]:
    """Effective valid records, sorted by index (order-invariance of every metric)."""
    return [r for _, r in sorted(latest_by_index(records).items()) if r.valid]


# --------------------------------------------------------------------------------------------
# Error statistics


@dataclass(frozen=True)
class ErrorStats:
    """Statistics of error_db = measured - reference over ``n`` matched points."""

    n: int
    mae_db: float | None
    rmse_db: float | None
    bias_db: float | None
    std_db: float | None
    pearson: float | None
    min_abs_db: float | None
    median_abs_db: float | None
    std_abs_db: float | None
    max_abs_db: float | None

    @classmethod
    def empty(cls) -> ErrorStats:
        return cls(0, None, None, None, None, None, None, None, None, None)

    def to_json_dict(self) -> dict[str, Any]:
        return {"compared": self.n} | {name: _opt(getattr(self, name))
                                       for name in self.__dataclass_fields__ if name != "n"}


def pearson_rho(x: Iterable[float], y: Iterable[float]) -> float | None:
    """Pearson correlation; None with < 2 points or a (numerically) constant series."""
    a = np.asarray(list(x), dtype=float)
    b = np.asarray(list(y), dtype=float)
    if a.shape != b.shape:
        raise ValueError(f"pearson_rho: length mismatch {a.size} vs {b.size}")
    if a.size < 2:
        return None
    da = a - a.mean()
    db = b - b.mean()
    va = float(np.dot(da, da))
    vb = float(np.dot(db, db))
    scale_a = max(float(np.dot(a, a)), 1e-300)
    scale_b = max(float(np.dot(b, b)), 1e-300)
    if va <= _CONSTANT_REL_VAR * scale_a or vb <= _CONSTANT_REL_VAR * scale_b:
        return None
    # Normalized deviations: for tiny (still non-constant) series va * vb underflows to 0.
    ua, ub = da / np.max(np.abs(da)), db / np.max(np.abs(db))
    rho = float(np.dot(ua, ub) / math.sqrt(float(np.dot(ua, ua)) * float(np.dot(ub, ub))))
    return max(-1.0, min(1.0, rho))


def error_stats(measured_dbm: Iterable[float], reference_dbm: Iterable[float]) -> ErrorStats:
    """Error statistics of paired measured/reference values (same length, same order)."""
    m = np.asarray(list(measured_dbm), dtype=float)
    ref = np.asarray(list(reference_dbm), dtype=float)
    if m.shape != ref.shape:
        raise ValueError(f"error_stats: length mismatch {m.size} vs {ref.size}")
    if m.size == 0:
        return ErrorStats.empty()
    e = m - ref
    a = np.abs(e)
    return ErrorStats(
        n=int(m.size),
        mae_db=float(a.mean()),
        rmse_db=float(math.sqrt(float(np.mean(e * e)))),
        bias_db=float(e.mean()),
        std_db=float(e.std()),
        pearson=pearson_rho(m, ref),
        min_abs_db=float(a.min()),
        median_abs_db=float(np.median(a)),
        std_abs_db=float(a.std()),
        max_abs_db=float(a.max()),
    )


def errors_by_index(records: Iterable[PointRecord],
                    reference: Reference | None) -> dict[int, float]:
    """error_db per index for valid records that have a reference value."""
    records = list(records)
    ref = resolve_reference(records, reference)
    return {r.index: float(r.power_dbm) - ref[r.index]  # type: ignore[arg-type]
            for r in _valid_sorted(records) if r.index in ref}


def above_mask(records: Iterable[PointRecord], ref: Mapping[int, float],
               dynamic_range_db: float) -> frozenset[int]:
    """Indices of the valid records whose reference lies within ``dynamic_range_db`` of the
    largest reference of their sphere (radius): the points the mask keeps."""
    shells: dict[float, list[PointRecord]] = {}
    for r in _valid_sorted(records):
        if r.index in ref:
            shells.setdefault(r.radius_m, []).append(r)
    keep: set[int] = set()
    for shell in shells.values():
        peak = max(ref[r.index] for r in shell)
        keep |= {r.index for r in shell if ref[r.index] >= peak - dynamic_range_db}
    return frozenset(keep)


def _paired(records: list[PointRecord], ref: dict[int, float]) -> tuple[list[float], list[float]]:
    valid = [r for r in records if r.index in ref]
    return [float(r.power_dbm) for r in valid], [ref[r.index] for r in valid]  # type: ignore


# --------------------------------------------------------------------------------------------
# Per-ring breakdown


@dataclass(frozen=True)
class RingMetrics:
    """Metrics of one theta ring (one radius, one theta) of the grid."""

    radius_m: float
    theta_deg: float
    points: int
    measured: int
    coverage: float
    mean_prx_dbm: float | None
    max_prx_dbm: float | None
    errors: ErrorStats

    def to_json_dict(self) -> dict[str, Any]:
        return {"radius_m": self.radius_m, "theta_deg": self.theta_deg, "points": self.points,
                "measured": self.measured, "coverage": self.coverage,
                "mean_prx_dbm": _opt(self.mean_prx_dbm), "max_prx_dbm": _opt(self.max_prx_dbm),
                "compared": self.errors.n, "mae_db": _opt(self.errors.mae_db),
                "rmse_db": _opt(self.errors.rmse_db), "max_abs_db": _opt(self.errors.max_abs_db),
                "pearson": _opt(self.errors.pearson)}


def ring_breakdown(records: Iterable[PointRecord],
                   reference: Reference | None = None) -> tuple[RingMetrics, ...]:
    """Metrics per (radius_m, theta_deg) ring, sorted by radius then theta.

    Rings come from the records present (any status), so unreachable points count against a
    ring's coverage; points never journaled are invisible here (see coverage / completeness).
    """
    latest = latest_by_index(records)
    ref = resolve_reference(latest.values(), reference)
    rings: dict[tuple[float, float], list[PointRecord]] = {}
    for _, r in sorted(latest.items()):
        _, theta, radius = r.key
        rings.setdefault((radius, theta), []).append(r)
    out = []
    for (radius, theta), ring in sorted(rings.items()):
        valid = [r for r in ring if r.valid]
        powers = [float(r.power_dbm) for r in valid]  # type: ignore[arg-type]
        out.append(RingMetrics(
            radius_m=radius, theta_deg=theta, points=len(ring), measured=len(valid),
            coverage=len(valid) / len(ring),
            mean_prx_dbm=float(np.mean(powers)) if powers else None,
            max_prx_dbm=max(powers) if powers else None,
            errors=error_stats(*_paired(valid, ref)),
        ))
    return tuple(out)


# --------------------------------------------------------------------------------------------
# Timing


@dataclass(frozen=True)
class TimingMetrics:
    """Lab-time and planning statistics of a run.

    ``estimated_lab_s`` = sum over records of motion + settle + dwell + acquire (the lab
    timeline the scan needs; planning compute is excluded because it is wall-clock measured
    and differs run to run). ``lab_timeline_s`` is the largest journaled ``lab_time_s``.
    """

    estimated_lab_s: float
    lab_timeline_s: float
    motion_s_total: float
    settle_s_total: float
    dwell_s_total: float
    acquire_s_total: float
    dwell_s_per_point: float | None
    lab_s_per_point: float | None
    planning_median_ms: float | None
    planning_p95_ms: float | None
    path_length_rad_mean: float | None
    home_fallbacks: int

    def to_json_dict(self) -> dict[str, Any]:
        return {name: _opt(getattr(self, name)) if name != "home_fallbacks" else
                self.home_fallbacks for name in self.__dataclass_fields__}


def timing_metrics(records: Iterable[PointRecord]) -> TimingMetrics:
    """Timing statistics over all records (any status, every polarization: the lab time a
    scan takes; planning over planned points)."""
    recs = [r for _, r in sorted(latest_by_key(records).items(),
                                 key=lambda kv: (kv[0][0], POLARIZATIONS.index(kv[0][1])))]
    motion = sum(r.motion_s for r in recs)
    settle = sum(r.settle_s for r in recs)
    dwell = sum(r.dwell_s for r in recs)
    acquire = sum(r.acquire_s for r in recs)
    total = motion + settle + dwell + acquire
    acquired = [r for r in recs if r.status in ("measured", "invalid")]
    planned = [r for r in recs if r.planner]
    planning = np.asarray([r.planning_ms for r in planned], dtype=float)
    return TimingMetrics(
        estimated_lab_s=total,
        lab_timeline_s=max((r.lab_time_s for r in recs), default=0.0),
        motion_s_total=motion, settle_s_total=settle, dwell_s_total=dwell,
        acquire_s_total=acquire,
        dwell_s_per_point=(sum(r.dwell_s for r in acquired) / len(acquired)
                           if acquired else None),
        lab_s_per_point=total / len(recs) if recs else None,
        planning_median_ms=float(np.median(planning)) if planning.size else None,
        planning_p95_ms=float(np.percentile(planning, 95)) if planning.size else None,
        path_length_rad_mean=(float(np.mean([r.path_length_rad for r in planned]))
                              if planned else None),
        home_fallbacks=sum(1 for r in recs if r.home_fallback),
    )


# --------------------------------------------------------------------------------------------
# Scan metrics


@dataclass(frozen=True)
class ScanMetrics:
    """All metrics of one scan; :meth:`to_json_dict` carries the ``run --json`` keys."""

    points: int
    measured: int
    coverage: float
    reference_missing: int
    errors: ErrorStats
    snr_db: float | None
    noise_floor_dbm: float | None
    max_prx_dbm: float | None
    peak_phi_deg: float | None
    peak_theta_deg: float | None
    reference_peak_phi_deg: float | None
    reference_peak_theta_deg: float | None
    rings: tuple[RingMetrics, ...]
    timing: TimingMetrics
    # The errors over the points above the dynamic-range mask (None: no mask asked for).
    dynamic_range_db: float | None = None
    masked_errors: ErrorStats | None = None

    # Flat accessors for the headline numbers.
    @property
    def compared(self) -> int:
        return self.errors.n

    @property
    def mae_db(self) -> float | None:
        return self.errors.mae_db

    @property
    def rmse_db(self) -> float | None:
        return self.errors.rmse_db

    @property
    def std_db(self) -> float | None:
        return self.errors.std_db

    @property
    def pearson(self) -> float | None:
        return self.errors.pearson

    def to_json_dict(self) -> dict[str, Any]:
        """JSON-safe dict (None for undefined values, never NaN)."""
        e = self.errors
        t = self.timing
        return {
            "points": self.points,
            "measured": self.measured,
            "coverage": self.coverage,
            "compared": e.n,
            "reference_missing": self.reference_missing,
            "mae_db": _opt(e.mae_db),
            "rmse_db": _opt(e.rmse_db),
            "std_db": _opt(e.std_db),
            "bias_db": _opt(e.bias_db),
            "pearson": _opt(e.pearson),
            "snr_db": _opt(self.snr_db),
            "noise_floor_dbm": _opt(self.noise_floor_dbm),
            "max_prx_dbm": _opt(self.max_prx_dbm),
            "peak_theta_deg": _opt(self.peak_theta_deg),
            "peak_phi_deg": _opt(self.peak_phi_deg),
            "reference_peak_theta_deg": _opt(self.reference_peak_theta_deg),
            "reference_peak_phi_deg": _opt(self.reference_peak_phi_deg),
            "min_abs_db": _opt(e.min_abs_db),
            "median_abs_db": _opt(e.median_abs_db),
            "std_abs_db": _opt(e.std_abs_db),
            "max_abs_db": _opt(e.max_abs_db),
            "planning_median_ms": _opt(t.planning_median_ms),
            "planning_p95_ms": _opt(t.planning_p95_ms),
            "estimated_lab_s": _opt(t.estimated_lab_s),
            "timing": t.to_json_dict(),
            "rings": [ring.to_json_dict() for ring in self.rings],
            "above_mask": None if self.masked_errors is None else
            {"dynamic_range_db": self.dynamic_range_db} | self.masked_errors.to_json_dict(),
        }


def coverage(records: Iterable[PointRecord], expected: int | Iterable[int]) -> float:
    """Distinct valid measured expected indices / number of expected points.

    ``expected`` is a count (indices 0..n-1, the scan order) or the expected index set.
    """
    expected_set = (frozenset(range(expected)) if isinstance(expected, int)
                    else frozenset(int(i) for i in expected))
    if not expected_set:
        return 0.0
    valid = {r.index for r in _valid_sorted(records)}
    return len(valid & expected_set) / len(expected_set)


def peak_direction(records: Iterable[PointRecord],
                   power_by_index: Mapping[int, float] | None = None
                   ) -> tuple[float, float, float] | None:
    """(power_dbm, phi_deg, theta_deg) of the strongest valid point; lowest index on ties.

    With ``power_by_index`` the powers are taken from it (e.g. the reference) instead.
    """
    best: tuple[float, float, float] | None = None
    for r in _valid_sorted(records):
        if power_by_index is None:
            power = float(r.power_dbm)  # type: ignore[arg-type]
        elif r.index in power_by_index:
            power = float(power_by_index[r.index])
        else:
            continue
        if best is None or power > best[0]:  # strict: the first (lowest index) max wins
            best = (power, r.phi_deg, r.theta_deg)
    return best


def per_point_snr_db(records: Iterable[PointRecord],
                     noise_floor_dbm: float | None = None) -> dict[int, float]:
    """power_dbm - noise floor per valid point (the record's own floor if none is given)."""
    out = {}
    for r in _valid_sorted(records):
        floor = noise_floor_dbm if noise_floor_dbm is not None else r.noise_floor_dbm
        if floor is not None:
            out[r.index] = float(r.power_dbm) - float(floor)  # type: ignore[arg-type]
    return out


def compute_scan_metrics(records: Iterable[PointRecord], reference: Reference | None = None,
                         *, expected: int | Iterable[int] | None = None,
                         noise_floor_dbm: float | None = None,
                         dynamic_range_db: float | None = None) -> ScanMetrics:
    """Every Table V-VII metric of one scan (see the module doc for definitions).

    ``expected``: count or index set of the grid; defaults to the indices present in records.
    ``dynamic_range_db``: the mask the errors are given over a second time (None: no mask).
    """
    records = list(records)
    latest = latest_by_index(records)
    if expected is None:
        expected_set = frozenset(latest)
    elif isinstance(expected, int):
        expected_set = frozenset(range(expected))
    else:
        expected_set = frozenset(int(i) for i in expected)
    valid = _valid_sorted(records)
    ref = resolve_reference(records, reference)
    m, rv = _paired(valid, ref)
    errors = error_stats(m, rv)

    peak = peak_direction(valid)
    ref_peak = peak_direction(valid, ref) if ref else None
    if noise_floor_dbm is None:
        floors = [r.noise_floor_dbm for r in valid if r.noise_floor_dbm is not None]
        noise_floor_dbm = float(np.median(floors)) if floors else None
    snr = (peak[0] - noise_floor_dbm) if (peak and noise_floor_dbm is not None) else None
    masked = None
    if dynamic_range_db is not None:
        keep = above_mask(valid, ref, dynamic_range_db)
        masked = error_stats(*_paired([r for r in valid if r.index in keep], ref))

    return ScanMetrics(
        points=len(expected_set),
        measured=len(valid),
        coverage=coverage(records, expected_set),
        reference_missing=(len(valid) - errors.n) if reference else len(valid),
        errors=errors,
        snr_db=snr,
        noise_floor_dbm=noise_floor_dbm,
        max_prx_dbm=peak[0] if peak else None,
        peak_phi_deg=peak[1] if peak else None,
        peak_theta_deg=peak[2] if peak else None,
        reference_peak_phi_deg=ref_peak[1] if ref_peak else None,
        reference_peak_theta_deg=ref_peak[2] if ref_peak else None,
        rings=ring_breakdown(records, reference),
        timing=timing_metrics(records),
        dynamic_range_db=dynamic_range_db,
        masked_errors=masked,
    )


# --------------------------------------------------------------------------------------------
# Repeat-scan comparison


@dataclass(frozen=True)
class RepeatComparison:
    """Repeat-scan agreement of two runs of the same grid (Table V repeatability)."""

    points_compared: int
    mae_db: float | None
    rmse_db: float | None
    max_abs_db: float | None
    pearson: float | None

    def to_json_dict(self) -> dict[str, Any]:
        return {"mae_db": _opt(self.mae_db), "points_compared": self.points_compared,
                "rmse_db": _opt(self.rmse_db), "max_abs_db": _opt(self.max_abs_db),
                "pearson": _opt(self.pearson)}


def repeat_scan_mae(records_a: Iterable[PointRecord], records_b: Iterable[PointRecord],
                    *, label_a: str = "run A", label_b: str = "run B") -> RepeatComparison:
    """Compare two scans point by point (matched by index, valid in both).

    The same index must denote the same grid point in both runs; otherwise the runs are not
    repeats and ScenarioError(label_b, "index N", ...) is raised.
    """
    a = latest_by_index(records_a)
    b = latest_by_index(records_b)
    for i in sorted(a.keys() & b.keys()):
        if a[i].key != b[i].key:
            raise ScenarioError(label_b, f"index {i}",
                                f"point (phi, theta, r) = {b[i].key} differs from {label_a}'s "
                                f"{a[i].key}; the runs do not share a grid")
    common = [i for i in sorted(a.keys() & b.keys()) if a[i].valid and b[i].valid]
    pa = [float(a[i].power_dbm) for i in common]  # type: ignore[arg-type]
    pb = [float(b[i].power_dbm) for i in common]  # type: ignore[arg-type]
    stats = error_stats(pa, pb)
    return RepeatComparison(points_compared=stats.n, mae_db=stats.mae_db,
                            rmse_db=stats.rmse_db, max_abs_db=stats.max_abs_db,
                            pearson=stats.pearson)
