"""Regression bands from the spread over noise seeds: what a scenario's ``[expect]`` should hold.

A band must hold for every seed of the twin and still catch a regression of a tenth of a dB, so
it is the observed range over seeds widened by a margin: ``max(2 sigma, floor)`` on each side
for continuous metrics (MAE, RMSE, rho, max P_rx, estimated lab time), the observed set for peak directions (grid
values). Pure functions over run summaries; running the seeds is the caller's business.
"""

from __future__ import annotations

import math
import statistics
from collections.abc import Mapping, Sequence

from raptar_twin.scenario.expect_spec import BAND_METRICS

#: Smallest half-margin per metric (dB, or 1 for rho): measurement resolution of the twin.
MARGIN_FLOOR = {"mae_db": 0.05, "rmse_db": 0.05, "pearson": 0.001, "max_prx_dbm": 0.2,
                "estimated_lab_s": 10.0}
SIGMA_FACTOR = 2.0
DIRECTION_METRICS = ("peak_theta_deg", "peak_phi_deg")
assert set(BAND_METRICS) == {*MARGIN_FLOOR, *DIRECTION_METRICS}


def suggest_bands(summaries: Sequence[Mapping[str, float | None]],
                  metrics: Sequence[str] = BAND_METRICS) -> dict[str, tuple[float, float]]:
    """(low, high) per metric from runs of one scenario that differ only in their noise seed.

    Metrics a run did not measure (None) are skipped; a metric no run measured gets no band."""
    out: dict[str, tuple[float, float]] = {}
    for metric in metrics:
        values = [float(s[metric]) for s in summaries if s.get(metric) is not None]
        if not values:
            continue
        if metric in DIRECTION_METRICS:
            out[metric] = (min(values), max(values))
            continue
        sigma = statistics.stdev(values) if len(values) > 1 else 0.0
        margin = max(SIGMA_FACTOR * sigma, MARGIN_FLOOR[metric])
        low, high = min(values) - margin, max(values) + margin
        if metric == "pearson":
            low, high = max(low, -1.0), min(high, 1.0)
        out[metric] = (_round(low, metric, down=True), _round(high, metric, down=False))
    return out


def _round(value: float, metric: str, *, down: bool) -> float:
    """Outward rounding to a readable step (0.01 dB, 0.0001 for rho, 1 s of lab time)."""
    step = {"pearson": 1e-4, "estimated_lab_s": 1.0}.get(metric, 1e-2)
    n = math.floor(value / step) if down else math.ceil(value / step)
    return round(n * step, 6)
