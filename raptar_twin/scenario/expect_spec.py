"""The ``[expect]`` section: the CI regression bands a run of the scenario is judged by, and
the tolerances against an accepted baseline run (``[expect.baseline]``)."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

from raptar_twin.toml_table import Table

#: Metrics of a run summary that ``[expect]`` may bound two-sided: ``metric = [low, high]``.
BAND_METRICS = ("mae_db", "rmse_db", "pearson", "max_prx_dbm", "peak_theta_deg", "peak_phi_deg",
                "estimated_lab_s")


@dataclass(frozen=True)
class BaselineTolerances:
    """How far a run may drift from an accepted baseline run of the same scenario
    (``[expect.baseline]``): per-point power difference, MAE and rho drift, coverage drop."""

    power_diff_db_max: float = 0.5
    mae_drift_db_max: float = 0.1
    pearson_drift_max: float = 0.002
    coverage_drop_max: float = 0.0

    def judge(self, base: Mapping[str, Any], now: Mapping[str, Any],
              power_diffs_db: Sequence[float]) -> list[tuple[str, Any, str, bool]]:
        """(metric, value, limit, holds) of the drift of the metrics ``now`` from ``base`` (run
        summaries: ``mae_db``, ``pearson``, ``coverage``) and of the largest per-point power
        difference; each limit holds at its value."""
        largest = max(power_diffs_db, default=0.0)
        rows = [("baseline.power_diff_db_max", largest, f"<= {self.power_diff_db_max:g}",
                 largest <= self.power_diff_db_max)]
        for metric, limit in (("mae_db", self.mae_drift_db_max),
                              ("pearson", self.pearson_drift_max)):
            a, b = base.get(metric), now.get(metric)
            drift = None if a is None or b is None else abs(b - a)
            rows.append((f"baseline.{metric}_drift", drift, f"<= {limit:g}",
                         drift is not None and drift <= limit))
        drop = (base.get("coverage") or 0.0) - (now.get("coverage") or 0.0)
        rows.append(("baseline.coverage_drop", drop, f"<= {self.coverage_drop_max:g}",
                     drop <= self.coverage_drop_max))
        return rows


@dataclass(frozen=True)
class ExpectSpec:
    """CI regression bands for a scenario run on the twin (None / absent: not checked).

    ``bands``: two-sided (metric, low, high) for :data:`BAND_METRICS`, derived from the spread
    over noise seeds (``raptar-twin check --suggest``); ``coverage_min`` and ``repeat_mae_db_max``
    are one-sided by nature.
    """

    coverage_min: float | None = None
    repeat_mae_db_max: float | None = None
    bands: tuple[tuple[str, float, float], ...] = ()
    baseline: BaselineTolerances = BaselineTolerances()

    def band(self, metric: str) -> tuple[float, float] | None:
        return next(((lo, hi) for m, lo, hi in self.bands if m == metric), None)

    def judge(self, summary: Mapping[str, Any]) -> list[tuple[str, Any, str, bool]]:
        """(metric, value, band, holds) for the coverage floor and every two-sided band, judged
        on a run summary (the ``run --json`` keys). The repeat-scan band needs a second run and
        is judged by the check study."""
        rows = []
        if self.coverage_min is not None:
            value = summary.get("coverage")
            rows.append(("coverage", value, f">= {self.coverage_min:g}",
                         value is not None and value >= self.coverage_min))
        for metric, low, high in self.bands:
            value = summary.get(metric)
            rows.append((metric, value, f"[{low:g}, {high:g}]",
                         value is not None and low <= value <= high))
        return rows

    def judge_repeat(self, repeat_mae_db: float | None) -> tuple[str, Any, str, bool]:
        """(metric, value, limit, holds) of the repeat-scan MAE (None: the repeat run failed);
        the limit holds at its value."""
        limit = self.repeat_mae_db_max
        assert limit is not None, "judge_repeat needs repeat_mae_db_max"
        return ("repeat_mae_db", repeat_mae_db, f"<= {limit:g}",
                repeat_mae_db is not None and repeat_mae_db <= limit)

    def violations(self, summary: Mapping[str, Any]) -> list[str]:
        """One line per band the run summary breaks (empty: every declared band holds)."""
        return [f"{metric} {value} outside {band}"
                for metric, value, band, ok in self.judge(summary) if not ok]


def read_expect(t: Table) -> ExpectSpec:
    bands = []
    for metric in BAND_METRICS:
        band = t.numbers(metric, None, length=2)
        if band is None:
            continue
        low, high = band
        if low > high:
            raise t.error(metric, f"band [{low}, {high}] has low above high")
        bands.append((metric, float(low), float(high)))
    return t.finished(ExpectSpec(
        coverage_min=t.number("coverage_min", None, ge=0.0, le=1.0),
        repeat_mae_db_max=t.number("repeat_mae_db_max", None, gt=0.0),
        bands=tuple(bands),
        baseline=_baseline_tolerances(t.table("baseline")),
    ))


def _baseline_tolerances(t: Table) -> BaselineTolerances:
    d = BaselineTolerances()
    return t.finished(BaselineTolerances(
        power_diff_db_max=t.number("power_diff_db_max", d.power_diff_db_max, ge=0.0, le=60.0),
        mae_drift_db_max=t.number("mae_drift_db_max", d.mae_drift_db_max, ge=0.0, le=60.0),
        pearson_drift_max=t.number("pearson_drift_max", d.pearson_drift_max, ge=0.0, le=2.0),
        coverage_drop_max=t.number("coverage_drop_max", d.coverage_drop_max, ge=0.0, le=1.0),
    ))
