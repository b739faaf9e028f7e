"""Radius convergence: from which radius on does the normalized angular distribution stop changing?

For each pair of adjacent scan radii the measured powers on the directions both radii sampled
(same phi and theta; at the pole different phi are different probe rolls, so they stay apart)
are normalized to their own peak over those common directions and subtracted; the step's MAE
and maximum of that difference (dB) say how much the shape changed. Normalizing on the common
set, not on each radius's whole grid, keeps a grid step that misses the other grid's peak from
counting as a change of shape. The convergence radius is the smallest radius from which every
further step has an MAE below the threshold; with no such step (the last one already too large)
the run has not converged within its radii.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from raptar_twin.records import PointRecord

DEFAULT_CONVERGENCE_THRESHOLD_DB = 0.5
#: Fewer common directions than this cannot show a change of shape (one is always 0 dB).
MIN_COMMON_DIRECTIONS = 3
CONVERGENCE_PLOT = "convergence.png"
CONVERGENCE_DPI = 150

Direction = tuple[float, float]  # (phi_deg, theta_deg) as in the record's point key


@dataclass(frozen=True)
class ConvergenceStep:
    """The change of the peak-normalized distribution from ``radius_from_m`` to ``radius_to_m``;
    ``mae_db`` / ``max_db`` are None with fewer than MIN_COMMON_DIRECTIONS common directions."""

    radius_from_m: float
    radius_to_m: float
    directions: int
    mae_db: float | None
    max_db: float | None

    def below(self, threshold_db: float) -> bool:
        return self.mae_db is not None and self.mae_db < threshold_db

    def to_json_dict(self) -> dict[str, Any]:
        return {"radius_from_m": self.radius_from_m, "radius_to_m": self.radius_to_m,
                "directions": self.directions, "mae_db": self.mae_db, "max_db": self.max_db}


@dataclass(frozen=True)
class RadiusConvergence:
    """Every adjacent-radius step (ascending radius) and the convergence radius (None: not
    converged within the run's radii)."""

    threshold_db: float
    steps: tuple[ConvergenceStep, ...]
    convergence_radius_m: float | None

    @property
    def radii_m(self) -> tuple[float, ...]:
        return (self.steps[0].radius_from_m, *(s.radius_to_m for s in self.steps))

    def to_json_dict(self) -> dict[str, Any]:
        return {"threshold_db": self.threshold_db, "criterion": "mae_db",
                "convergence_radius_m": self.convergence_radius_m,
                "steps": [s.to_json_dict() for s in self.steps]}


def _step(r_a: float, a: Mapping[Direction, float], r_b: float,
          b: Mapping[Direction, float]) -> ConvergenceStep:
    common = sorted(set(a) & set(b))
    if len(common) < MIN_COMMON_DIRECTIONS:
        return ConvergenceStep(r_a, r_b, len(common), None, None)
    va = np.array([a[d] for d in common], dtype=float)
    vb = np.array([b[d] for d in common], dtype=float)
    diff = np.abs((va - va.max()) - (vb - vb.max()))
    return ConvergenceStep(r_a, r_b, len(common), float(diff.mean()), float(diff.max()))


def convergence_from_powers(powers_dbm: Mapping[float, Mapping[Direction, float]],
                            threshold_db: float = DEFAULT_CONVERGENCE_THRESHOLD_DB
                            ) -> RadiusConvergence | None:
    """The convergence of ``{radius_m: {(phi_deg, theta_deg): power_dbm}}``; None with fewer
    than two radii (nothing to compare)."""
    if not (math.isfinite(threshold_db) and threshold_db > 0):
        raise ValueError(f"convergence threshold must be a finite number > 0 dB, got "
                         f"{threshold_db!r}")
    radii = sorted(r for r, values in powers_dbm.items() if values)
    if len(radii) < 2:
        return None
    steps = tuple(_step(a, powers_dbm[a], b, powers_dbm[b]) for a, b in zip(radii, radii[1:]))
    k = len(steps)
    while k > 0 and steps[k - 1].below(threshold_db):
        k -= 1
    converged = radii[k] if k < len(steps) else None
    return RadiusConvergence(float(threshold_db), steps, converged)


def radius_convergence(records: Iterable[PointRecord],
                       threshold_db: float = DEFAULT_CONVERGENCE_THRESHOLD_DB
                       ) -> RadiusConvergence | None:
    """The convergence of a run's valid measurements (probe along e_theta; for a point measured
    more than once the last record counts); None for a single-radius run."""
    powers: dict[float, dict[Direction, float]] = {}
    for r in records:
        if getattr(r, "polarization", "theta") != "theta":
            continue
        phi, theta, radius = r.key
        shell = powers.setdefault(radius, {})
        if r.valid and r.power_dbm is not None:
            shell[(phi, theta)] = float(r.power_dbm)
        elif r.status != "fault":  # a later terminal record that is not a measurement wins
            shell.pop((phi, theta), None)
    return convergence_from_powers(powers, threshold_db)


def convergence_figure(convergence: RadiusConvergence) -> Figure:
    """MAE and maximum of each step's normalized difference, plotted at the step's inner
    radius, with the threshold and the converged range (from the convergence radius on)."""
    fig = Figure(figsize=(7.0, 4.4), dpi=CONVERGENCE_DPI)
    FigureCanvasAgg(fig)
    ax = fig.add_subplot()
    radii_cm = [r * 100 for r in convergence.radii_m]
    steps = [s for s in convergence.steps if s.mae_db is not None]
    inner_cm = [s.radius_from_m * 100 for s in steps]
    ax.plot(inner_cm, [s.mae_db for s in steps], "o-", color="#1f77b4", label="MAE")
    ax.plot(inner_cm, [s.max_db for s in steps], "s--", color="#ff7f0e", ms=4, label="max")
    ax.axhline(convergence.threshold_db, color="#d62728", lw=1.0,
               label=f"threshold {convergence.threshold_db:g} dB (on the MAE)")
    if convergence.convergence_radius_m is not None:
        ax.axvspan(convergence.convergence_radius_m * 100, radii_cm[-1], color="#2ca02c",
                   alpha=0.12, label="converged")
    ax.set_xlabel("radius r_i (cm); each point compares r_i with the next radius")
    ax.set_ylabel("|normalized difference| (dB)")
    ax.set_xticks(radii_cm)
    ax.set_xlim(radii_cm[0] - 0.5, radii_cm[-1] + 0.5)
    ax.tick_params(labelsize=8)
    ax.set_ylim(bottom=0.0)
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=8, loc="upper right")
    title = ("Radius convergence: not converged within the measured radii"
             if convergence.convergence_radius_m is None else
             f"Radius convergence: converged from r = "
             f"{convergence.convergence_radius_m * 100:g} cm")
    ax.set_title(title, fontsize=10)
    fig.tight_layout()
    return fig
