"""The order a scan visits its grid points in.

``rows`` and ``serpentine`` visit the points in index order (``scenario.grid.scan_points``).
``optimized`` visits the same points in the tour of :mod:`raptar_twin.motion.tour`: a
deterministic function of the scenario (its own planner, seed 0), computed on first use and
cached per scenario text, never at load time (``validate`` stays fast). Indices are the grid
keys in every order, so journals, completeness and resume do not depend on the tour; a run
stores its visiting order in ``meta.json`` (``scan_order``) and a resumed run continues that one.
With several polarizations each visited point is measured in all of them back to back
(``scenario.grid.measurements``); the stored order lists each grid index once.
"""

from __future__ import annotations

from collections.abc import Sequence

from raptar_twin.errors import ScenarioError
from raptar_twin.scenario.grid import ScanPoint, measurements, scan_points
from raptar_twin.scenario.spec import Scenario

META_KEY = "scan_order"
_TOURS: dict[str, tuple[ScanPoint, ...]] = {}


def visiting_order(scenario: Scenario) -> tuple[ScanPoint, ...]:
    """The measurements of ``scenario`` (grid points, each in its polarizations) in the order
    the scan makes them."""
    return measurements(_point_order(scenario), scenario.grid.polarizations)


def _point_order(scenario: Scenario) -> tuple[ScanPoint, ...]:
    points = scan_points(scenario.grid)
    if scenario.grid.order != "optimized":
        return points
    cached = _TOURS.get(scenario.hash)
    if cached is None:
        from raptar_twin.motion.point_motion import MotionPlanner
        from raptar_twin.motion.tour import optimized_tour

        cached = optimized_tour(MotionPlanner(scenario, seed=0), points,
                                scenario.grid.polarizations).points
        _TOURS[scenario.hash] = cached
    return cached


def serpentine_points(scenario: Scenario) -> tuple[ScanPoint, ...]:
    """The measurements of ``scenario`` in serpentine order (what ``plan`` compares against)."""
    from dataclasses import replace

    return measurements(scan_points(replace(scenario.grid, order="serpentine")),
                        scenario.grid.polarizations)


def order_meta(scenario: Scenario, points: Sequence[ScanPoint]) -> dict:
    """The ``meta.json`` entry of a visiting order (none for the index-order ones)."""
    if scenario.grid.order != "optimized":
        return {}
    return {META_KEY: list(dict.fromkeys(p.index for p in points))}


def stored_order(scenario: Scenario, meta: dict, source: str) -> tuple[ScanPoint, ...]:
    """The visiting order a run's ``meta.json`` stored, checked to be a permutation of the grid;
    the scenario's own order when it stored none."""
    stored = meta.get(META_KEY)
    if stored is None:
        return visiting_order(scenario)
    return measurements(_stored_points(scenario, stored, source), scenario.grid.polarizations)


def _stored_points(scenario: Scenario, stored, source: str) -> tuple[ScanPoint, ...]:
    points = scan_points(scenario.grid)
    if (not isinstance(stored, list) or not all(type(i) is int for i in stored)
            or sorted(stored) != list(range(len(points)))):
        raise ScenarioError(source, META_KEY, f"must list each of the {len(points)} grid "
                            "indices once")
    return tuple(points[i] for i in stored)
