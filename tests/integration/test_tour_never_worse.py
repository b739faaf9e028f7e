"""``order = "optimized"`` is never slower than serpentine, on every shipped scenario.

The oracle is the dry plan (``campaign.dry_run``), which plans and times every measurement the
scan makes in the order it makes them (each polarization's roll included) independently of the
tour's own bookkeeping: the optimized order's planned motion time must not exceed the
serpentine one's, and the tour's model of both must be what the dry plan drives."""

from __future__ import annotations

from dataclasses import replace

import pytest

from raptar_twin.campaign import order as order_mod
from raptar_twin.campaign.dry_run import motion_time_s, plan_motions
from raptar_twin.campaign.order import serpentine_points, visiting_order
from raptar_twin.motion.point_motion import MotionPlanner
from raptar_twin.motion.tour import optimized_tour
from raptar_twin.scenario.grid import measurements, scan_points
from raptar_twin.scenario.loader import load_scenario, shipped_scenario_names

pytestmark = pytest.mark.slow  # a tour and two dry plans per scenario
# 1,440 points: minutes of IK and planning; run with -m extended.
LONG = {"campaign_13_radii"}
TIME_TOL_S = 1e-6


def _params():
    return [pytest.param(name, marks=pytest.mark.extended) if name in LONG else name
            for name in shipped_scenario_names()]


@pytest.mark.parametrize("name", _params())
def test_the_optimized_order_is_never_slower_than_serpentine(name):
    shipped = load_scenario(name)
    scenario = replace(shipped, grid=replace(shipped.grid, order="optimized"))
    grid = scan_points(scenario.grid)
    tour = optimized_tour(MotionPlanner(scenario, seed=0), grid, scenario.grid.polarizations)
    order_mod._TOURS.pop(scenario.hash, None)
    visit = visiting_order(scenario)
    assert visit == measurements(tour.points, scenario.grid.polarizations)
    assert sorted(p.index for p in tour.points) == list(range(len(grid)))

    mp = MotionPlanner(scenario, seed=0)
    optimized_s = motion_time_s(plan_motions(scenario, motion_planner=mp, points=visit))
    serpentine_s = motion_time_s(plan_motions(scenario, motion_planner=mp,
                                              points=serpentine_points(scenario)))
    assert optimized_s <= serpentine_s + TIME_TOL_S, (optimized_s, serpentine_s)
    # The tour priced every move the scan makes: its model is the dry plan's motion time.
    assert tour.model_motion_s == pytest.approx(optimized_s, abs=1e-6)
    assert tour.base_model_motion_s == pytest.approx(serpentine_s, abs=1e-6)


def test_the_dual_polarization_tour_prices_the_roll_and_beats_serpentine():
    """The case that was slower than serpentine when the tour ignored the probe's roll."""
    shipped = load_scenario("table4_8cm_20deg_dualpol")
    scenario = replace(shipped, grid=replace(shipped.grid, order="optimized"))
    grid = scan_points(scenario.grid)
    co_only = optimized_tour(MotionPlanner(scenario, seed=0), grid)
    both = optimized_tour(MotionPlanner(scenario, seed=0), grid, scenario.grid.polarizations)
    # Each point is measured twice, rolled by 90 deg between: the priced scan costs more than
    # the co-polar walk alone, and the tour still beats serpentine walked the same way.
    assert both.base_model_motion_s > co_only.base_model_motion_s
    assert both.model_motion_s < both.base_model_motion_s
