"""Scenario grid -> ordered scan points.

Order: shells in the order the scenario lists them; within a shell, theta rings ascending; within
a ring, phi ascending ("rows") or alternating direction ring by ring ("serpentine", which saves the
long joint-7 unwind between rings). The theta = 0 ring keeps all its phi points: the probe rolls
in place at the pole, which the published point counts include.

"optimized" lays the points out (and indexes them) as serpentine; the scan then visits them in a
motion-optimal order (``raptar_twin.campaign.order``), which needs IK and so lives above this
layer. The index stays the point's grid key either way: the journal names points by it, and
reading a journal never needs the tour.

With ``[grid] polarizations = ["theta", "phi"]`` each point is measured twice, back to back
(:func:`measurements`): the probe's E-field along e_theta, then, rolled 90 deg about its
boresight, along e_phi. Both readings of a point are then seconds apart, so DUT drift and
chain drift do not enter their ratio (the cross-polar level), and the roll is a short wrist
move at the same position; alternating which polarization comes first point by point lets
the next point start from the roll the last one ended in (on the 8 cm grid: 1048 s of motion
against 1451 s without the alternation and 672 s in two whole passes,
``bench/bench_polarization_order.py``). A (point, polarization) pair is one measurement: its
key is (index, polarization).
"""

from __future__ import annotations

import itertools
from collections.abc import Sequence
from dataclasses import dataclass, replace
from typing import TYPE_CHECKING

from raptar_twin.records import CO_POLARIZATION
from raptar_twin.scenario.grid_spec import GridSpec
from raptar_twin.scenario.spec import Scenario

if TYPE_CHECKING:  # numpy only for the poses: counting and listing points (validate, status)
    import numpy as np  # starts without it

#: Probe roll about its boresight that puts its E-field along each polarization's unit vector.
POLARIZATION_ROLL_DEG: dict[str, float] = {"theta": 0.0, "phi": 90.0}


@dataclass(frozen=True)
class ScanPoint:
    index: int  # position in scan order, the journal key (with the polarization)
    phi_deg: float
    theta_deg: float
    radius_m: float
    polarization: str = CO_POLARIZATION

    @property
    def scan_key(self) -> tuple[int, str]:
        return (self.index, self.polarization)

    @property
    def roll_deg(self) -> float:
        return POLARIZATION_ROLL_DEG[self.polarization]


def measurements(points: Sequence[ScanPoint],
                 polarizations: Sequence[str]) -> tuple[ScanPoint, ...]:
    """Each point in every polarization, back to back, the polarization order alternating from
    one point to the next (see module doc); the points themselves when only the co-polar one."""
    if tuple(polarizations) == (CO_POLARIZATION,):
        return tuple(points)
    out: list[ScanPoint] = []
    for k, point in enumerate(points):
        pols = polarizations if k % 2 == 0 else polarizations[::-1]
        out.extend(replace(point, polarization=p) for p in pols)
    return tuple(out)


def scan_points(grid: GridSpec) -> tuple[ScanPoint, ...]:
    points: list[ScanPoint] = []
    ring = 0
    for shell in grid.shells:
        n_phi = round(360.0 / shell.dphi_deg)
        phis = [round((grid.phi_start_deg + k * shell.dphi_deg) % 360.0, 9) for k in range(n_phi)]
        for theta in shell.theta_deg:
            alternate = grid.order in ("serpentine", "optimized") and ring % 2 == 1
            ordered = phis[::-1] if alternate else phis
            start = len(points)
            points.extend([ScanPoint(start + i, phi, theta, shell.radius_m)
                           for i, phi in enumerate(ordered)])
            ring += 1
    return tuple(points)


@dataclass(frozen=True)
class LatticePoint:
    """A point ``[grid.refine]`` may add: on the grid's lattice bisected ``level`` times (the
    coarsest bisection it appears at), never a base grid point."""

    phi_deg: float
    theta_deg: float
    radius_m: float
    level: int
    shell: int


def _level(k: int, levels: int) -> int:
    """Bisection level at which lattice step k (of a cell split 2**levels ways) first appears."""
    if k == 0:
        return 0
    return levels - ((k & -k).bit_length() - 1 if k % (1 << levels) else levels)


def refinement_lattice(grid: GridSpec) -> tuple[LatticePoint, ...]:
    """Every point refinement may add, shell by shell: phi at dphi / 2**levels, theta bisected
    between adjacent rings; not the pole (theta 0 at another phi is only a roll of the probe),
    not beyond the outer rings. Deterministic, so a journal's added points can be checked."""
    if grid.refine is None:
        return ()
    levels = grid.refine.levels
    split = 1 << levels
    out: list[LatticePoint] = []
    for s, shell in enumerate(grid.shells):
        n_phi = round(360.0 / shell.dphi_deg) * split
        step = shell.dphi_deg / split
        phis = [(round((grid.phi_start_deg + k * step) % 360.0, 9), _level(k % split, levels))
                for k in range(n_phi)]
        rings = sorted(set(shell.theta_deg))
        thetas = [(rings[0], 0)] if rings else []
        for t_a, t_b in itertools.pairwise(rings):
            thetas += [(round(t_a + m * (t_b - t_a) / split, 9), _level(m, levels))
                       for m in range(1, split + 1)]
        for theta, level_theta in thetas:
            for phi, level_phi in phis:
                level = max(level_theta, level_phi)
                if level == 0 or theta == 0.0:
                    continue
                out.append(LatticePoint(phi, theta, shell.radius_m, level, s))
    return tuple(out)


def sphere_centre_transform(scenario: Scenario) -> np.ndarray:
    """T_base_centre: sphere-centre frame (axes parallel to the base frame) in the base frame."""
    from raptar_twin.geometry import make_transform

    return make_transform(None, scenario.rig.sphere_centre_m)


def nominal_probe_poses(scenario: Scenario, points=None) -> list[np.ndarray]:
    """Nominal probe aperture targets (base frame) for the scenario's grid, each rolled for its
    point's polarization."""
    from raptar_twin.geometry import probe_pose

    T_centre = sphere_centre_transform(scenario)
    pts = scan_points(scenario.grid) if points is None else points
    return [probe_pose(T_centre, p.phi_deg, p.theta_deg, p.radius_m,
                       POLARIZATION_ROLL_DEG[getattr(p, "polarization", CO_POLARIZATION)])
            for p in pts]
