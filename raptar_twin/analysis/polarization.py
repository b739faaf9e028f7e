"""Co- and cross-polar readings of a dual-polarization scan: per-polarization statistics.

The probe's "theta" reading (E-field along e_theta) is the co-polar one every headline metric
uses; "phi" (the probe rolled 90 deg) is the cross-polar one. Per polarization: how many points
were measured, the errors against that polarization's own reference (the free-space link with
the probe rolled the same way), the peak. Across both: the cross-polar discrimination on
boresight, co minus cross in dB at the theta = 0 point where the co-polar reading is largest
(there the probe's E-field lies along the DUT's), which for a linearly polarized DUT is the
declared discrimination (``rf.cross_pol_floor_db``), and the peak of the total power (the sum of
both readings in linear units).
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from typing import Any

from raptar_twin.analysis.metrics import ErrorStats, error_stats
from raptar_twin.records import CO_POLARIZATION, PointRecord, latest_by_index

CROSS_POLARIZATION = "phi"


def total_power_dbm(co_dbm: float, cross_dbm: float) -> float:
    """The power of both readings together: their sum in linear units (mW), in dBm."""
    return 10.0 * math.log10(10.0 ** (co_dbm / 10.0) + 10.0 ** (cross_dbm / 10.0))


@dataclass(frozen=True)
class PolarizationStats:
    """One polarization's readings; errors against its own reference."""

    polarization: str
    expected: int
    measured: int
    errors: ErrorStats
    max_prx_dbm: float | None
    peak_phi_deg: float | None
    peak_theta_deg: float | None

    def to_json_dict(self) -> dict[str, Any]:
        return {"expected": self.expected, "measured": self.measured,
                "mae_db": self.errors.mae_db, "rmse_db": self.errors.rmse_db,
                "max_abs_db": self.errors.max_abs_db, "max_prx_dbm": self.max_prx_dbm,
                "peak_phi_deg": self.peak_phi_deg, "peak_theta_deg": self.peak_theta_deg}


@dataclass(frozen=True)
class PolarizationSummary:
    """Co- and cross-polar statistics of a run and what they say together."""

    co: PolarizationStats
    cross: PolarizationStats
    boresight_xpd_db: float | None  # co - cross on boresight (None: no valid pair there)
    boresight_phi_deg: float | None  # the theta = 0 point it was read at
    declared_xpd_db: float | None  # the DUT's declared discrimination (twin: -cross_pol_floor)
    max_total_dbm: float | None
    pairs: int  # points with a valid reading in both polarizations

    def to_json_dict(self) -> dict[str, Any]:
        return {"co": CO_POLARIZATION, "cross": CROSS_POLARIZATION,
                CO_POLARIZATION: self.co.to_json_dict(),
                CROSS_POLARIZATION: self.cross.to_json_dict(),
                "boresight_xpd_db": self.boresight_xpd_db,
                "boresight_phi_deg": self.boresight_phi_deg,
                "declared_xpd_db": self.declared_xpd_db,
                "max_total_dbm": self.max_total_dbm, "pairs": self.pairs}


def _stats(polarization: str, latest: Mapping[int, PointRecord], reference: Mapping[int, float],
           expected: int) -> PolarizationStats:
    valid = [r for _, r in sorted(latest.items()) if r.valid]
    paired = [r for r in valid if r.index in reference]
    errors = error_stats([float(r.power_dbm) for r in paired],  # type: ignore[arg-type]
                         [reference[r.index] for r in paired])
    peak = max(valid, key=lambda r: (r.power_dbm, -r.index), default=None)
    return PolarizationStats(polarization, expected, len(valid), errors,
                             None if peak is None else peak.power_dbm,
                             None if peak is None else peak.phi_deg,
                             None if peak is None else peak.theta_deg)


def polarization_summary(records: Iterable[PointRecord],
                         references: Mapping[str, Mapping[int, float]], expected: int,
                         declared_xpd_db: float | None = None) -> PolarizationSummary:
    """The co/cross summary of ``records``; ``references``: reference power per index for each
    polarization; ``expected``: grid points per polarization."""
    records = list(records)
    co = latest_by_index(records, CO_POLARIZATION)
    cross = latest_by_index(records, CROSS_POLARIZATION)
    both = sorted(i for i in co.keys() & cross.keys() if co[i].valid and cross[i].valid)
    boresight = [i for i in both if co[i].theta_deg == 0.0]
    if boresight:  # the innermost shell's pole
        inner = min(co[i].radius_m for i in boresight)
        boresight = [i for i in boresight if co[i].radius_m == inner]
    at = max(boresight, key=lambda i: (co[i].power_dbm, -i), default=None)
    totals = [total_power_dbm(co[i].power_dbm, cross[i].power_dbm)  # type: ignore[arg-type]
              for i in both]
    return PolarizationSummary(
        co=_stats(CO_POLARIZATION, co, references.get(CO_POLARIZATION, {}), expected),
        cross=_stats(CROSS_POLARIZATION, cross, references.get(CROSS_POLARIZATION, {}), expected),
        boresight_xpd_db=None if at is None else co[at].power_dbm - cross[at].power_dbm,
        boresight_phi_deg=None if at is None else co[at].phi_deg,
        declared_xpd_db=declared_xpd_db,
        max_total_dbm=max(totals, default=None),
        pairs=len(both),
    )


def polarization_section(summary: PolarizationSummary | None) -> list[str]:
    """report.md's co-/cross-polar section (nothing for a single-polarization run)."""
    if summary is None:
        return []

    def db(value: float | None) -> str:
        return "-" if value is None else f"{value:.2f}"

    rows = [(CO_POLARIZATION + " (co-polar)", summary.co),
            (CROSS_POLARIZATION + " (cross-polar, probe rolled 90 deg)", summary.cross)]
    lines = ["", "## Co- and cross-polar", "",
             "| polarization | measured | MAE (dB) | RMSE (dB) | max P_rx (dBm) "
             "| peak (phi, theta) |",
             "|---|---|---|---|---|---|"]
    for name, s in rows:
        peak = "-" if s.peak_phi_deg is None else f"({s.peak_phi_deg:g}, {s.peak_theta_deg:g})"
        lines.append(f"| {name} | {s.measured} / {s.expected} | {db(s.errors.mae_db)} | "
                     f"{db(s.errors.rmse_db)} | {db(s.max_prx_dbm)} | {peak} |")
    lines.append("")
    where = ("" if summary.boresight_phi_deg is None
             else f" (theta 0, phi {summary.boresight_phi_deg:g} deg)")
    lines.append(f"Cross-polar discrimination on boresight{where}: "
                 f"{db(summary.boresight_xpd_db)} dB"
                 + ("" if summary.declared_xpd_db is None
                    else f"; declared {summary.declared_xpd_db:.2f} dB") + ".")
    lines.append(f"Peak total power (co + cross, summed in mW over {summary.pairs} points with "
                 f"both readings): {db(summary.max_total_dbm)} dBm.")
    return lines
