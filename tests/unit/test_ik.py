"""IK: every Table IV point has an admissible, exact, collision-free configuration."""

from __future__ import annotations

import numpy as np
import pytest

from raptar_twin.arm import get_profile
from raptar_twin.campaign.dry_run import plan_motions
from raptar_twin.cell.collision import CollisionChecker
from raptar_twin.cell.scene import nominal_scene
from raptar_twin.geometry import pose_error, roll_about_z
from raptar_twin.motion.ik import IKSolver
from raptar_twin.scenario.grid import nominal_probe_poses, scan_points
from raptar_twin.scenario.loader import load_scenario
from raptar_twin.scenario.spec import parse_scenario

from ..conftest import TABLE_IV, scenario_path

FLANGE_TOL_M = 1e-5
FLANGE_TOL_RAD = 1e-4


def _solver(scenario, **kw):
    scene = nominal_scene(scenario.rig)
    checker = CollisionChecker(scene, scenario.ik.min_clearance_m)
    return IKSolver(checker, get_profile(scenario.robot.profile), scenario.ik,
                    home_q_rad=scenario.robot.home_q_rad, **kw)


@pytest.mark.parametrize("name", sorted(TABLE_IV))
def test_every_table_iv_point_has_an_admissible_configuration(name):
    scenario = load_scenario(scenario_path(name))
    solver = _solver(scenario)
    independent = CollisionChecker(solver.scene, 0.0)  # fresh checker, no clearance margin
    profile = get_profile(scenario.robot.profile)
    q = np.array(scenario.robot.home_q_rad)
    for point, T_probe in zip(scan_points(scenario.grid), nominal_probe_poses(scenario)):
        result = solver.solve(T_probe, q)
        assert result.best is not None, f"{point}: {result.reason}"
        q = np.array(result.best.q_rad)
        T_flange, T_probe_reached = solver.scene.fk(q)
        # The goal is the probe target, or it rolled 180 deg about the boresight.
        T_goal = roll_about_z(T_probe, result.best.roll_rad)
        dp, dr = pose_error(T_flange, solver.scene.flange_from_probe(T_goal))
        assert dp < FLANGE_TOL_M and dr < FLANGE_TOL_RAD, (point, dp, dr)
        assert np.linalg.norm(T_probe_reached[:3, 3] - T_probe[:3, 3]) < FLANGE_TOL_M
        assert np.allclose(T_probe_reached[:3, 2], T_probe[:3, 2], atol=FLANGE_TOL_RAD)
        # The polarization axis is the same line either way.
        assert abs(abs(float(T_probe_reached[:3, 0] @ T_probe[:3, 0])) - 1.0) < FLANGE_TOL_RAD
        assert profile.contains(q)
        assert independent.check(q).free


def test_unreachable_radius_reports_zero_with_a_reason_per_point():
    # The upper cap of a 0.9 m sphere is out of reach. (Lower rings pass over the robot's own
    # base, e.g. theta 30 deg, phi 180 deg sits 0.9 m above it, and are reachable.)
    scenario = parse_scenario("""
name = "too_far"
[grid]
[[grid.shells]]
radius_m = 0.9
dphi_deg = 30
theta_deg = [0, 15]
""", "too_far.toml")
    motions = plan_motions(scenario)
    assert len(motions) == 24
    assert not any(m.reachable for m in motions)
    for m in motions:
        assert m.reason and ("unreachable" in m.reason or "no admissible" in m.reason)


def test_rejections_carry_reasons_and_max_clearance_selection_differs():
    scenario = load_scenario(scenario_path("table4_4cm_15deg"))
    poses = nominal_probe_poses(scenario)
    least = _solver(scenario)
    from dataclasses import replace

    clear_spec = replace(scenario.ik, selection="max_clearance")
    widest = IKSolver(least.checker, least.profile, clear_spec,
                      home_q_rad=scenario.robot.home_q_rad)
    home = np.array(scenario.robot.home_q_rad)
    differs = 0
    for T in poses[::10]:
        a, b = least.solve(T, home), widest.solve(T, home)
        assert a.best is not None and b.best is not None
        assert all(r.reason for r in a.rejections)
        assert b.best.clearance_m == max(x.clearance_m for x in b.admissible)
        assert b.best.motion_rad >= a.best.motion_rad - 1e-12
        differs += a.best.q_rad != b.best.q_rad
    assert differs > 0


def test_limit_filter_uses_the_scenario_profile():
    scenario = load_scenario(scenario_path("table4_8cm_20deg"))
    panda = _solver(scenario)
    fr3 = IKSolver(panda.checker, get_profile("fr3"), scenario.ik)
    home = np.array(scenario.robot.home_q_rad)
    T = nominal_probe_poses(scenario)[30]
    res = fr3.solve(T, home)
    for adm in res.admissible:
        assert get_profile("fr3").contains(np.array(adm.q_rad))
    assert any("joint limits" in r.reason for r in res.rejections + panda.solve(T, home).rejections)


def test_mink_continuation_reaches_a_target_from_a_nearby_start():
    scenario = load_scenario(scenario_path("table4_8cm_20deg"))
    solver = _solver(scenario)
    home = np.array(scenario.robot.home_q_rad)
    q_true = home + np.array([0.05, -0.04, 0.03, 0.06, -0.05, 0.04, 0.1])
    T_target, _ = solver.scene.fk(q_true)
    q, converged = solver._mink_solver().solve(T_target, home)
    assert converged
    dp, dr = pose_error(solver.scene.fk(q)[0], T_target)
    assert dp < FLANGE_TOL_M and dr < FLANGE_TOL_RAD


def test_mink_fallback_finds_a_configuration_when_every_analytic_branch_is_blocked():
    """With a q7 sweep of one sample far from any admissible q7, the analytic set is blocked
    (bracket vs link6 outside q7's free band) and the continuation from q_start takes over."""
    from dataclasses import replace

    scenario = load_scenario(scenario_path("table4_8cm_20deg"))
    spec = replace(scenario.ik, q7_samples=1)
    base = _solver(scenario)
    solver = IKSolver(base.checker, base.profile, spec, home_q_rad=scenario.robot.home_q_rad)
    solver.q7_sweep = np.array([-1.5])  # the bracket arm hits link5/6 at this q7
    home = np.array(scenario.robot.home_q_rad)
    T_probe = nominal_probe_poses(scenario)[1]
    result = solver.solve(T_probe, np.append(home[:6], -1.5))
    assert result.best is not None and result.best.source == "mink"
    assert any("collision" in r.reason for r in result.rejections)
    T_goal = roll_about_z(T_probe, result.best.roll_rad)
    dp, dr = pose_error(solver.scene.fk(np.array(result.best.q_rad))[0],
                        solver.scene.flange_from_probe(T_goal))
    assert dp < FLANGE_TOL_M and dr < FLANGE_TOL_RAD
    assert solver.checker.check(np.array(result.best.q_rad)).free
