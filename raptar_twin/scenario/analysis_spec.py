"""The ``[analysis]`` section: how a run is analysed (the convergence threshold between radii)."""

from __future__ import annotations

from dataclasses import dataclass

from raptar_twin.toml_table import Table


@dataclass(frozen=True)
class AnalysisSpec:
    """How a run is analysed (``[analysis]``): ``convergence_threshold_db`` is the MAE of the
    peak-normalized difference between adjacent radii below which the distribution counts as
    no longer changing (``analysis.convergence``)."""

    convergence_threshold_db: float = 0.5


def read_analysis(t: Table) -> AnalysisSpec:
    spec = AnalysisSpec(convergence_threshold_db=t.number(
        "convergence_threshold_db", AnalysisSpec().convergence_threshold_db, gt=0.0, le=60.0))
    t.finish()
    return spec
