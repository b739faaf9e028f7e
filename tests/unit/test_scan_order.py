"""Motion-optimal scan order: the closed-form edge cost is the trajectory's duration, the tour is
a permutation the scan really drives faster than serpentine, and the order stays out of loading
and journal reading."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest

from raptar_twin.arm import get_profile
from raptar_twin.campaign import order as order_mod
from raptar_twin.campaign.dry_run import motion_time_s, plan_motions
from raptar_twin.campaign.order import (
    order_meta,
    serpentine_points,
    stored_order,
    visiting_order,
)
from raptar_twin.errors import ScenarioError
from raptar_twin.motion.point_motion import MotionPlanner
from raptar_twin.motion.tour import (
    _nearest_neighbour,
    _path_cost,
    _two_opt,
    optimized_tour,
)
from raptar_twin.motion.trajectory import straight_duration_s, time_parameterize
from raptar_twin.scenario.grid import scan_points
from raptar_twin.scenario.spec import parse_scenario

from ..conftest import scenario_path


def optimized_8cm():
    text = scenario_path("table4_8cm_20deg").read_text()
    return parse_scenario(text.replace('order = "serpentine"', 'order = "optimized"'), "opt8.toml")


@pytest.mark.parametrize("scaling", [0.05, 0.3, 1.0])
def test_straight_duration_is_the_time_parameterized_duration(scaling):
    profile = get_profile("panda")
    rng = np.random.default_rng(1)
    for k in range(120):
        q_a = rng.uniform(-1.0, 1.0, 7)
        q_b = q_a + rng.normal(0.0, 1.0, 7) * 10 ** rng.uniform(-4, 0)
        if k % 4 == 0:  # one joint only, down to tiny moves (jerk-limited regime)
            q_b = q_a.copy()
            q_b[k % 7] += 10 ** rng.uniform(-5, 0)
        expected = time_parameterize(np.vstack([q_a, q_b]), profile, scaling=scaling).duration_s
        assert float(straight_duration_s(q_a, q_b, profile, scaling)) == pytest.approx(
            expected, abs=1e-12)
    assert float(straight_duration_s(q_a, q_a, profile, scaling)) == 0.0
    batch = straight_duration_s(q_a[None, None], rng.uniform(-1, 1, (3, 4, 7)), profile, scaling)
    assert batch.shape == (3, 4)


def test_two_opt_untangles_a_shuffled_line_and_never_lengthens():
    x = np.random.default_rng(2).permutation(30).astype(float)
    x[0] = -1.0  # the fixed start at one end
    cost = np.abs(x[:, None] - x[None, :])
    shuffled = [0, *np.random.default_rng(3).permutation(np.arange(1, 30))]
    untangled = _two_opt(list(shuffled), cost)
    assert untangled[0] == 0 and sorted(untangled) == list(range(30))
    assert _path_cost(untangled, cost) == pytest.approx(x.max() - x[0])  # straight along the line
    assert _path_cost(_two_opt(_nearest_neighbour(cost), cost), cost) <= _path_cost(
        _nearest_neighbour(cost), cost)


def test_optimized_order_is_a_deterministic_permutation_driven_faster_than_serpentine():
    scenario = optimized_8cm()
    grid = scan_points(scenario.grid)
    tour = optimized_tour(MotionPlanner(scenario, seed=0), grid)
    order_mod._TOURS.clear()
    first = visiting_order(scenario)
    assert first == tour.points  # a function of the scenario
    assert visiting_order(scenario) is first  # computed once
    assert sorted(p.index for p in first) == list(range(len(grid)))
    assert all(grid[p.index] == p for p in first)  # the index stays the grid key
    assert [p.index for p in first] != list(range(len(grid)))
    assert order_meta(scenario, first) == {"scan_order": [p.index for p in first]}

    mp = MotionPlanner(scenario, seed=0)
    motions = plan_motions(scenario, motion_planner=mp)
    serpentine = plan_motions(scenario, motion_planner=mp, points=serpentine_points(scenario))
    assert [m.point for m in motions] == list(first)
    assert motion_time_s(motions) < motion_time_s(serpentine)
    # The tour's cost model is what the scan drives (the same IK choice, planner and timing).
    assert tour.model_motion_s == pytest.approx(motion_time_s(motions), abs=1e-6)
    assert tour.base_model_motion_s == pytest.approx(motion_time_s(serpentine), abs=1e-6)
    # Collision checked: every planned motion of the optimized scan is valid in the scene.
    for motion in motions:
        assert motion.reachable and mp.planner.is_path_valid(motion.plan.waypoints_rad)


def test_serpentine_scenarios_keep_index_order_and_their_plan_figures():
    text = scenario_path("table4_8cm_20deg").read_text()
    scenario = parse_scenario(text)
    assert visiting_order(scenario) == scan_points(scenario.grid)
    assert order_meta(scenario, visiting_order(scenario)) == {}
    optimized = optimized_8cm()
    # Indexed identically: a journal of either names the same grid points.
    assert scan_points(optimized.grid) == scan_points(scenario.grid)


def test_stored_order_is_used_on_resume_and_must_be_a_permutation():
    scenario = optimized_8cm()
    reverse = list(range(72))[::-1]
    assert [p.index for p in stored_order(scenario, {"scan_order": reverse}, "m")] == reverse
    for bad in ([0, 1, 2], reverse[:-1] + [1], "0,1", [0.0] * 72):
        with pytest.raises(ScenarioError, match="scan_order"):
            stored_order(scenario, {"scan_order": bad}, "meta.json")


def test_loading_an_optimized_scenario_computes_no_tour():
    code = ("import sys; from raptar_twin.scenario.loader import load_scenario; "
            "from raptar_twin.scenario.grid import scan_points; "
            f"s = load_scenario({str(scenario_path('table4_8cm_20deg'))!r}); "
            "scan_points(s.grid); "
            "assert not any(m.startswith(('mujoco', 'ompl', 'raptar_twin.motion')) "
            "for m in sys.modules), sorted(sys.modules)")
    subprocess.run([sys.executable, "-c", code], check=True)
    with pytest.raises(ScenarioError, match="optimized"):
        parse_scenario('name = "t"\n[grid]\norder = "fastest"\n[[grid.shells]]\nradius_m = 0.05\n'
                       'dphi_deg = 90\ntheta_deg = [0]\n')
