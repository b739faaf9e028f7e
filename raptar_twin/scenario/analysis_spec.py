"""The ``[analysis]`` section: how a run is analysed (the convergence threshold between radii,
the dynamic range the error statistics are given over a second time)."""

from __future__ import annotations

from dataclasses import dataclass

from raptar_twin.toml_table import Table


@dataclass(frozen=True)
class AnalysisSpec:
    """How a run is analysed (``[analysis]``): ``convergence_threshold_db`` is the MAE of the
    peak-normalized difference between adjacent radii below which the distribution counts as
    no longer changing (``analysis.convergence``); ``dynamic_range_db``: the report gives the
    error statistics a second time over the points whose reference lies within this many dB of
    its sphere's peak (``analysis.metrics``), leaving out the nulls where the analyzer reads
    its noise floor. 20 dB keeps the points 10 dB or more above the floor of a scan with 30 dB
    of SNR, where MAX HOLD's noise bias stays under a few tenths of a dB."""

    convergence_threshold_db: float = 0.5
    dynamic_range_db: float = 20.0


def read_analysis(t: Table) -> AnalysisSpec:
    default = AnalysisSpec()
    spec = AnalysisSpec(
        convergence_threshold_db=t.number("convergence_threshold_db",
                                          default.convergence_threshold_db, gt=0.0, le=60.0),
        dynamic_range_db=t.number("dynamic_range_db", default.dynamic_range_db,
                                  gt=0.0, le=200.0))
    t.finish()
    return spec
