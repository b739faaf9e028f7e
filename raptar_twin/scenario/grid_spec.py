"""The ``[grid]`` section: the shells (radii and their phi/theta lattices), the scan order, the
optional adaptive refinement and the polarizations measured at every point."""

from __future__ import annotations

import math
from dataclasses import dataclass

from raptar_twin.errors import unknown_choice
from raptar_twin.records import CO_POLARIZATION, POLARIZATIONS
from raptar_twin.toml_table import Table


#: The largest grid a scenario may declare (the 13-radius campaign has 1440 points).
MAX_POINTS = 100_000


SCAN_ORDERS = ("rows", "serpentine", "optimized")


@dataclass(frozen=True)
class Shell:
    """One radius of the scan: every (phi, theta) on it."""

    radius_m: float
    dphi_deg: float
    theta_deg: tuple[float, ...]


@dataclass(frozen=True)
class RefineSpec:
    """``[grid.refine]``: after the base grid, points added one at a time by bisecting grid
    cells where the measured pattern is least well predicted by its neighbours (leave-one-out
    error of a smooth interpolant), until every measured point is predicted within
    ``target_db`` or ``budget_points`` were added. Added points lie on the grid's lattice
    bisected ``levels`` times (cell edges and centres, theta between adjacent rings)."""

    budget_points: int
    target_db: float
    levels: int = 2


@dataclass(frozen=True)
class GridSpec:
    shells: tuple[Shell, ...]
    # "rows": phi ascending on every ring; "serpentine": alternate; "optimized": indexed as
    # serpentine, visited in a motion-optimal order (campaign.order)
    order: str = "serpentine"
    phi_start_deg: float = 0.0
    refine: RefineSpec | None = None  # None: the base grid only
    # Probe polarizations measured at every point ("theta" first: the co-polar reading).
    polarizations: tuple[str, ...] = (CO_POLARIZATION,)

    @property
    def point_count(self) -> int:
        """Grid points over all shells (without building them)."""
        return sum(round(360.0 / s.dphi_deg) * len(s.theta_deg) for s in self.shells)


def _theta_values(t: Table) -> tuple[float, ...]:
    if t.has("theta_deg"):
        values = t.numbers("theta_deg", ge=0.0, le=90.0)
        if list(values) != sorted(set(values)):
            raise t.error("theta_deg", "must be strictly increasing")
        return values
    theta_max = t.number("theta_max_deg", le=90.0, ge=0.0)
    theta_min = t.number("theta_min_deg", 0.0, ge=0.0, le=theta_max)
    step = t.number("dtheta_deg", gt=0.0)
    # Counted before anything is built: a tiny step would build billions of rings first.
    rings = (theta_max - theta_min) / step + 1e-9
    if not rings < MAX_POINTS:
        raise t.error("dtheta_deg", f"{step!r} deg gives {rings:.3g} theta rings; at most "
                      f"{MAX_POINTS} points per scenario")
    count = int(math.floor(rings)) + 1
    return tuple(round(theta_min + i * step, 9) for i in range(count))


def _shell(t: Table) -> Shell:
    radius = t.number("radius_m", gt=0.0, le=2.0)
    dphi = t.number("dphi_deg", gt=0.0, le=360.0)
    if not 360.0 / dphi <= MAX_POINTS:  # counted before the ring is ever built
        raise t.error("dphi_deg", f"{dphi!r} deg gives {360.0 / dphi:.3g} points per ring; at "
                      f"most {MAX_POINTS} points per scenario")
    if abs(360.0 / dphi - round(360.0 / dphi)) > 1e-9:
        raise t.error("dphi_deg", f"must divide 360 evenly, got {dphi!r}")
    shell = Shell(radius, dphi, _theta_values(t))
    t.finish()
    return shell


def _refine(t: Table) -> RefineSpec:
    spec = RefineSpec(int(t.number("budget_points", integer=True, ge=1, le=MAX_POINTS)),
                      t.number("target_db", gt=0.0, le=100.0),
                      int(t.number("levels", RefineSpec.levels, integer=True, ge=1, le=4)))
    t.finish()
    return spec


def _polarizations(t: Table) -> tuple[str, ...]:
    """``polarizations``: a list of distinct :data:`POLARIZATIONS` that holds the co-polar one
    (every metric and reference is co-polar); stored in the canonical order."""
    value = t.get("polarizations", [CO_POLARIZATION])
    if not isinstance(value, list) or not value:
        raise t.error("polarizations", "must be a non-empty array of strings; valid choices: "
                      + ", ".join(POLARIZATIONS))
    for i, item in enumerate(value):
        if item not in POLARIZATIONS:
            raise t.error(f"polarizations[{i}]", unknown_choice("polarization", item,
                                                                POLARIZATIONS))
        if item in value[:i]:
            raise t.error(f"polarizations[{i}]", f"{item!r} is listed twice")
    if CO_POLARIZATION not in value:
        raise t.error("polarizations", f"must include {CO_POLARIZATION!r}, the co-polar "
                      "reading the metrics and the reference are made of")
    return tuple(p for p in POLARIZATIONS if p in value)


def read_grid(t: Table) -> GridSpec:
    shells = tuple(_shell(s) for s in t.tables("shells"))
    refine = _refine(t.table("refine")) if t.has("refine") else None
    polarizations = _polarizations(t)
    if refine is not None and len(polarizations) > 1:
        # The refinement picks its next point from the co-polar journal; a second polarization
        # of each added point is not part of its rule yet.
        raise t.error("polarizations", "[grid.refine] measures the co-polar (theta) "
                      "polarization only; drop one of them")
    spec = GridSpec(shells, t.string("order", "serpentine", choices=SCAN_ORDERS),
                    t.number("phi_start_deg", 0.0, ge=0.0, lt=360.0), refine, polarizations)
    added = refine.budget_points if refine else 0
    if (spec.point_count + added) * len(polarizations) > MAX_POINTS:
        raise t.error("shells", f"{(spec.point_count + added) * len(polarizations)} "
                      "measurements (grid points with refine.budget_points, times "
                      f"polarizations); at most {MAX_POINTS} per scenario (split the campaign "
                      "into scenarios)")
    t.finish()
    return spec
