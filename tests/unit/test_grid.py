"""Grids reproduce Table IV exactly and scan orderings are what they claim."""

from __future__ import annotations

import pytest

from raptar_twin.scenario.grid import scan_points
from raptar_twin.scenario.loader import load_scenario
from raptar_twin.scenario.spec import parse_scenario

from ..conftest import TABLE_IV, scenario_path


@pytest.mark.parametrize("name,count", sorted(TABLE_IV.items()))
def test_table_iv_point_counts(name, count):
    points = scan_points(load_scenario(scenario_path(name)).grid)
    assert len(points) == count
    assert len({(p.phi_deg, p.theta_deg, p.radius_m) for p in points}) == count
    assert [p.index for p in points] == list(range(count))


def test_released_lab_script_grid_has_288_poses():
    points = scan_points(load_scenario(scenario_path("lab_script_17cm_10deg")).grid)
    assert len(points) == 288
    assert {p.theta_deg for p in points} == {float(t) for t in range(0, 71, 10)}


def test_full_campaign_covers_13_radii():
    scenario = load_scenario(scenario_path("campaign_13_radii"))
    radii = sorted({s.radius_m for s in scenario.grid.shells})
    assert radii == pytest.approx([r / 100 for r in range(3, 16)])
    steps = {(s.radius_m, s.dphi_deg) for s in scenario.grid.shells}
    for cm in range(3, 16):
        assert (cm / 100, 15.0 if cm % 2 == 0 else 20.0) in steps
    assert (0.05, 10.0) in steps


def _scenario(order):
    return parse_scenario(f"""
name = "t"
[grid]
order = "{order}"
[[grid.shells]]
radius_m = 0.05
dphi_deg = 90
theta_deg = [0, 30, 60]
""")


def test_rows_order_is_phi_ascending_on_every_ring():
    phis = [p.phi_deg for p in scan_points(_scenario("rows").grid)]
    assert phis == [0, 90, 180, 270] * 3


def test_serpentine_alternates_direction_and_keeps_rings_contiguous():
    points = scan_points(_scenario("serpentine").grid)
    assert [p.phi_deg for p in points] == [0, 90, 180, 270, 270, 180, 90, 0, 0, 90, 180, 270]
    assert [p.theta_deg for p in points] == [0] * 4 + [30] * 4 + [60] * 4
    # Ring changes happen at the same phi, so the probe only steps in theta there.
    assert points[3].phi_deg == points[4].phi_deg and points[7].phi_deg == points[8].phi_deg
