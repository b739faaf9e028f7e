"""What a run's report is made from: the records and their reference, the metrics, and what
the run directory and the scenario add (settings, objects' RF effect, polarization, radius
convergence), as one frozen value the figures and report.md are built from."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

from raptar_twin.analysis.convergence import RadiusConvergence
from raptar_twin.analysis.metrics import Reference, RepeatComparison, ScanMetrics
from raptar_twin.analysis.polarization import PolarizationSummary
from raptar_twin.records import (
    Completeness,
    PointRecord,
    TieRecord,
    check_completeness,
    latest_by_index,
)


@dataclass(frozen=True)
class ObjectEffect:
    """What the objects' RF roles change: dB per scan index (with minus without) and their names."""

    names: tuple[str, ...]
    effect_db: Mapping[int, float]


@dataclass(frozen=True)
class MeasurementSettings:
    """How the analyzer measured and what the scenario is, for the report."""

    description: str
    center_freq_hz: float
    span_hz: float
    rbw_hz: float
    vbw_hz: float
    sweep_points: int
    dwell: str  # "fixed" or "adaptive"
    dwell_s: float
    dwell_min_s: float
    dwell_max_s: float
    dut_freq_hz: float

    @classmethod
    def of(cls, scenario: Any) -> MeasurementSettings:
        """From a :class:`~raptar_twin.scenario.spec.Scenario`."""
        a = scenario.acquisition
        return cls(scenario.description, a.center_freq_hz, a.span_hz, a.rbw_hz, a.vbw_hz,
                   a.sweep_points, a.dwell, a.dwell_s, a.dwell_min_s, a.dwell_max_s,
                   scenario.rf.freq_hz)


@dataclass(frozen=True)
class ReportInputs:
    """Everything a report is drawn and written from.

    ``records``: the journal's records in journal order; ``completeness`` defaults to the check
    against indices 0..metrics.points-1 (index is the scan-order position); ``base_points``: with ``[grid.refine]``, the base grid's size (higher indices were added);
    ``polarization``: a dual-polarization run's co-/cross-polar summary; ``reference_source``:
    the reference's file, type and description; ``convergence``: a multi-radius run's radius
    convergence; ``settings``: the analyzer's settings and the scenario's description;
    ``phi_reference``: the reference of a dual-polarization scan's e_phi readings (by scan
    index), which the H-plane cut then shows; ``ties``: the journal's tie-point readings and
    ``tie_drift_db_max`` the limit they were judged by (``[health]``).
    """

    records: Sequence[PointRecord]
    reference: Reference | None
    metrics: ScanMetrics
    scenario_name: str
    meta: Mapping[str, Any] = field(default_factory=dict)
    completeness: Completeness | None = None
    repeat: RepeatComparison | None = None
    object_effect: ObjectEffect | None = None
    base_points: int | None = None
    polarization: PolarizationSummary | None = None
    reference_source: Mapping[str, Any] | None = None
    convergence: RadiusConvergence | None = None
    settings: MeasurementSettings | None = None
    phi_reference: Mapping[int, float] | None = None
    ties: Sequence[TieRecord] = ()
    tie_drift_db_max: float | None = None

    def __post_init__(self) -> None:
        object.__setattr__(self, "records", tuple(self.records))
        if self.completeness is None:
            object.__setattr__(self, "completeness",
                               check_completeness(self.records, range(self.metrics.points)))

    @property
    def faults(self) -> list[PointRecord]:
        """The journal's fault records (robot or instrument stopped, a reading taken again), in
        journal order."""
        return [r for r in self.records if r.status == "fault"]

    @property
    def added(self) -> list[PointRecord]:
        """The effective records of the points ``[grid.refine]`` added after ``base_points``."""
        if self.base_points is None:
            return []
        latest = [r for _, r in sorted(latest_by_index(self.records).items())]
        return [r for r in latest if r.index >= self.base_points]
