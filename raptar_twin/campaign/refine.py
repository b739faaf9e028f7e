"""Adaptive angular refinement (``[grid.refine]``): which point the scan adds next.

After the base grid, each added point goes where the measured pattern is least well predicted
by its neighbours. Per shell, the valid measured powers (dB) are fitted by a smooth interpolant
(polyharmonic cubic radial basis with a linear term, in the azimuthal-equidistant plane of the
hemisphere, shifted off the pole so the theta = 0 ring's rolls stay distinct points); Rippa's
closed form gives every point's leave-one-out error. A lattice point
(:func:`~raptar_twin.scenario.grid.refinement_lattice`) scores the mean leave-one-out error of
the measured points in its cell (within one lattice step of its level in phi and theta), so a
cell is bisected where its corners disagree with their neighbours, and a finer level opens only
once the coarser one around it has been measured. Refinement stops when every measured point is
predicted within ``target_db``, at ``budget_points`` added, or when no cell scores.

The choice is a pure function of the journal: added point k gets index ``n_base + k`` and is
selected from the records of the points before it, so a resumed run selects the same points.
The journal reader checks an added point against the lattice (not the selection).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass, replace

import numpy as np

from raptar_twin.records import (
    TERMINAL_STATUSES,
    PointRecord,
    latest_by_index,
    point_key,
)
from raptar_twin.scenario.grid import ScanPoint, scan_points
from raptar_twin.scenario.grid_spec import GridSpec

_SCORE_FLOOR_DB = 1e-9  # a cell whose neighbours are predicted exactly has nothing to add


def embed(theta_deg, phi_deg, pole_offset_deg: float) -> np.ndarray:
    """(N, 2) azimuthal-equidistant coordinates (rad), radius theta + pole_offset."""
    r = np.radians(np.asarray(theta_deg, float) + pole_offset_deg)
    p = np.radians(np.asarray(phi_deg, float))
    return np.stack([r * np.cos(p), r * np.sin(p)], axis=-1)


def _system(xy: np.ndarray) -> np.ndarray:
    d = np.linalg.norm(xy[:, None, :] - xy[None, :, :], axis=-1)
    n = len(xy)
    poly = np.hstack([np.ones((n, 1)), xy])
    a = np.zeros((n + 3, n + 3))
    a[:n, :n] = d ** 3
    a[:n, n:] = poly
    a[n:, :n] = poly.T
    return a


def loo_errors_db(xy: np.ndarray, values_db: np.ndarray) -> np.ndarray:
    """Leave-one-out error of the cubic-RBF interpolant at every sample (Rippa: c_i / A^-1_ii)."""
    n = len(xy)
    if n < 4:
        return np.zeros(n)
    inv = np.linalg.pinv(_system(xy))
    coef = inv[:, :n] @ np.asarray(values_db, float)
    return coef[:n] / np.diag(inv)[:n]


def interpolate_db(xy: np.ndarray, values_db: np.ndarray, at: np.ndarray) -> np.ndarray:
    """The cubic-RBF interpolant of the samples, evaluated at ``at`` (M, 2)."""
    n = len(xy)
    rhs = np.concatenate([np.asarray(values_db, float), np.zeros(3)])
    coef = np.linalg.lstsq(_system(xy), rhs, rcond=None)[0]
    d = np.linalg.norm(at[:, None, :] - xy[None, :, :], axis=-1)
    return d ** 3 @ coef[:n] + coef[n] + at @ coef[n + 1:]


def pole_offset_deg(grid: GridSpec, shell: int) -> float:
    """Half the shell's first theta step: the theta = 0 ring becomes a small circle."""
    rings = sorted(set(grid.shells[shell].theta_deg))
    return 0.5 * (rings[1] - rings[0]) if len(rings) > 1 else 1.0


def refined_points(grid: GridSpec, records: Iterable[PointRecord]) -> tuple[ScanPoint, ...]:
    """The added points a journal holds, by index (coordinates from their records)."""
    n_base = grid.point_count
    latest = latest_by_index(records)
    return tuple(ScanPoint(i, r.phi_deg, r.theta_deg, r.radius_m)
                 for i, r in sorted(latest.items()) if i >= n_base)


def journaled_points(grid: GridSpec, records: Sequence[PointRecord]) -> tuple[ScanPoint, ...]:
    """The base grid and the added points a journal holds, by index."""
    return scan_points(grid) + refined_points(grid, records)


def expected_indices(grid: GridSpec, records: Sequence[PointRecord]) -> list[int]:
    """Indices a complete run holds: the base grid, the added points so far and, while the
    refinement is not finished, the next one (so completeness reports it missing)."""
    indices = [p.index for p in journaled_points(grid, records)]
    pending = next_refinement(grid, records)
    if pending is not None and pending.index not in indices:
        indices.append(pending.index)
    return indices


def next_refinement(grid: GridSpec, records: Sequence[PointRecord]) -> ScanPoint | None:
    """The point the refinement measures next, or None when it is finished (or the grid has no
    ``[grid.refine]``). An added point journaled without a settled record comes first (resume)."""
    spec = grid.refine
    if spec is None:
        return None
    n_base = grid.point_count
    latest = latest_by_index(records)
    added = [i for i in latest if i >= n_base]
    for i in sorted(added):
        if latest[i].status not in TERMINAL_STATUSES:
            r = latest[i]
            return ScanPoint(i, r.phi_deg, r.theta_deg, r.radius_m)
    if len(added) >= spec.budget_points:
        return None
    choice = select(grid, latest.values())
    if choice is None:
        return None
    return replace(choice, index=n_base + len(added))


@dataclass(frozen=True)
class _Cell:
    """A cell of a shell's lattice: theta steps m0..m0+w, phi steps k0..k0+w (periodic)."""

    level: int
    m0: int
    k0: int
    w: int

    def corners(self) -> list[tuple[int, int]]:
        m, k, w = self.m0, self.k0, self.w
        return [(m, k), (m + w, k), (m, k + w), (m + w, k + w)]

    def bisection(self) -> list[tuple[int, int]]:
        """Centre first, then the edge midpoints: the points that split it into four."""
        m, k, h, w = self.m0, self.k0, self.w // 2, self.w
        return [(m + h, k + h), (m + h, k), (m + h, k + w), (m, k + h), (m + w, k + h)]

    def children(self) -> list[_Cell]:
        h = self.w // 2
        return [_Cell(self.level + 1, self.m0 + dm, self.k0 + dk, h)
                for dm in (0, h) for dk in (0, h)]


class _ShellLattice:
    """Lattice steps of one shell at the finest level: theta step m between adjacent rings,
    phi step k around the circle."""

    def __init__(self, grid: GridSpec, shell: int) -> None:
        spec = grid.refine
        assert spec is not None
        self.levels = spec.levels
        self.split = 1 << spec.levels
        sh = grid.shells[shell]
        self.radius_m = sh.radius_m
        self.rings = sorted(set(sh.theta_deg))
        self.n_k = round(360.0 / sh.dphi_deg) * self.split
        self.dphi_deg = sh.dphi_deg
        self.phi_start_deg = grid.phi_start_deg

    def theta_deg(self, m: int) -> float:
        ring, frac = divmod(m, self.split)
        if frac == 0:
            return self.rings[ring]
        t_a, t_b = self.rings[ring], self.rings[ring + 1]
        return round(t_a + frac * (t_b - t_a) / self.split, 9)

    def phi_deg(self, k: int) -> float:
        step = self.dphi_deg / self.split
        return round((self.phi_start_deg + (k % self.n_k) * step) % 360.0, 9)

    def key(self, m: int, k: int) -> tuple[float, float, float]:
        return point_key(self.phi_deg(k), self.theta_deg(m), self.radius_m)

    def open_points(self, cell: _Cell, used: set) -> list[tuple[int, int]]:
        """Its bisection points not yet measured (the pole's are only rolls: never)."""
        return [(m, k) for m, k in cell.bisection()
                if self.theta_deg(m) != 0.0 and self.key(m, k) not in used]

    def leaves(self, used: set) -> list[_Cell]:
        """Cells still to bisect: a cell whose bisection points are all measured is replaced by
        its four children, down to the finest level."""
        out: list[_Cell] = []
        stack = [_Cell(0, m, k, self.split)
                 for m in range(0, (len(self.rings) - 1) * self.split, self.split)
                 for k in range(0, self.n_k, self.split)][::-1]
        while stack:
            cell = stack.pop()
            if cell.level >= self.levels:
                continue
            if self.open_points(cell, used):
                out.append(cell)
            else:
                stack.extend(cell.children()[::-1])
        return out


def select(grid: GridSpec, effective: Iterable[PointRecord]) -> ScanPoint | None:
    """The next lattice point to measure (index -1: the caller numbers it), or None when the
    target is met or no cell scores. A cell scores the mean leave-one-out error of the measured
    points on it (corners and bisection points); the best cell's next open bisection point is
    the choice. Ties: the coarser cell, then the lattice order."""
    spec = grid.refine
    assert spec is not None
    effective = list(effective)
    used = {r.key for r in effective}
    best: tuple[tuple[float, int, int], ScanPoint] | None = None
    worst_loo = 0.0
    order = 0
    for s, shell in enumerate(grid.shells):
        measured = [r for r in effective if r.valid and r.power_dbm is not None
                    and math.isclose(r.radius_m, shell.radius_m, abs_tol=1e-12)]
        if len(measured) < 4:
            continue
        errors = np.abs(loo_errors_db(
            embed([r.theta_deg for r in measured], [r.phi_deg for r in measured],
                  pole_offset_deg(grid, s)), np.array([r.power_dbm for r in measured])))
        worst_loo = max(worst_loo, float(errors.max()))
        # The theta = 0 ring is the probe rolling at the pole: its points differ by polarization,
        # not by direction, so they are fitted but never drive a cell's score.
        error_at = {r.key: float(e) for r, e in zip(measured, errors) if r.theta_deg != 0.0}
        lattice = _ShellLattice(grid, s)
        for cell in lattice.leaves(used):
            order += 1
            scores = [error_at[key] for key in (lattice.key(m, k)
                                                for m, k in cell.corners() + cell.bisection())
                      if key in error_at]
            if not scores:
                continue
            rank = (float(np.mean(scores)), -cell.level, -order)
            if rank[0] > _SCORE_FLOOR_DB and (best is None or rank > best[0]):
                m, k = lattice.open_points(cell, used)[0]
                best = (rank, ScanPoint(-1, lattice.phi_deg(k), lattice.theta_deg(m),
                                        shell.radius_m))
    if best is None or worst_loo <= spec.target_db:
        return None
    return best[1]


def refine_offline(grid: GridSpec, measure: Callable[[Sequence[ScanPoint]], np.ndarray]
                   ) -> tuple[tuple[ScanPoint, ...], np.ndarray]:
    """The points a refined scan of ``grid`` measures and their powers, with ``measure``
    (points -> dBm) standing in for the cell, e.g. the twin's free-space reference: how the
    refinement would spend its budget on a known pattern, without a robot."""
    points = list(scan_points(grid))
    values = list(np.asarray(measure(points), float))
    records = [_synthetic(p, v) for p, v in zip(points, values)]
    while (point := next_refinement(grid, records)) is not None:
        value = float(np.asarray(measure([point]), float)[0])
        points.append(point)
        values.append(value)
        records.append(_synthetic(point, value))
    return tuple(points), np.array(values)


def _synthetic(point: ScanPoint, power_dbm: float) -> PointRecord:
    return PointRecord(index=point.index, phi_deg=point.phi_deg, theta_deg=point.theta_deg,
                       radius_m=point.radius_m, status="measured", power_dbm=float(power_dbm),
                       valid=True, lab_time_s=0.0, wall_time_utc="")


def interpolation_error_db(points: Sequence[ScanPoint], values_db, truth: Sequence[ScanPoint],
                           truth_db, pole_offset: float) -> tuple[float, float]:
    """(RMS, max) error (dB) of the cubic-RBF interpolant of the samples at ``truth``'s points
    (one shell), e.g. against a dense twin reference."""
    xy = embed([p.theta_deg for p in points], [p.phi_deg for p in points], pole_offset)
    at = embed([p.theta_deg for p in truth], [p.phi_deg for p in truth], pole_offset)
    error = interpolate_db(xy, np.asarray(values_db, float), at) - np.asarray(truth_db, float)
    return float(np.sqrt(np.mean(error ** 2))), float(np.max(np.abs(error)))
