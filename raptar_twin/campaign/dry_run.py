"""Offline dry plan of a whole scan (the ``plan`` command): IK + planning for every point.

The robot is assumed to arrive at each planned goal, so the next point plans from there, as in
the scan loop, in the order the scan visits the points (``campaign.order``). The estimated lab
time adds the timed trajectories, the dwell per measured point and the analyzer sweep time;
settling is measured by the twin during a run, not estimated here.
``sampling`` says whether the angular grid resolves the DUT (``scenario.sampling``). ``motion_s`` is the motion
part of the lab time; ``serpentine_motion_s`` the same for a serpentine scan of the grid
(planned again when the scenario uses another order), the yardstick of ``order = "optimized"``.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

import numpy as np

from raptar_twin.backends.pxa.scpi import auto_sweep_time_s
from raptar_twin.campaign.order import serpentine_points, visiting_order
from raptar_twin.motion.point_motion import MotionPlanner, PointMotion
from raptar_twin.scenario.grid import ScanPoint
from raptar_twin.scenario.sampling import sampling_adequacy
from raptar_twin.scenario.spec import Scenario


def percentile(values, q: float) -> float | None:
    return float(np.percentile(values, q)) if len(values) else None


def plan_motions(scenario: Scenario, *, planner: str | None = None, seed: int | None = 0,
                 progress: Callable[[int, int], None] | None = None,
                 motion_planner: MotionPlanner | None = None,
                 points: Sequence[ScanPoint] | None = None) -> list[PointMotion]:
    """Plan every point from the previous goal, in ``points``' order (default: the scan's)."""
    mp = motion_planner or MotionPlanner(scenario, planner=planner, seed=seed)
    points = visiting_order(scenario) if points is None else points
    q = mp.home_q
    out = []
    for i, point in enumerate(points):
        motion = mp.plan_point(point, q)
        if motion.reachable:
            q = motion.q_goal_rad
        out.append(motion)
        if progress:
            progress(i + 1, len(points))
    return out


def summarize(scenario: Scenario, motions: list[PointMotion]) -> dict:
    reachable = [m for m in motions if m.reachable]
    planning_ms = [m.plan.planning_time_s * 1e3 for m in reachable]
    ik_ms = [m.ik.solve_time_s * 1e3 for m in motions]
    acq = scenario.acquisition
    # An adaptive dwell is planned at its longest, so the estimate is an upper bound.
    dwell_s = acq.dwell_max_s if acq.adaptive else acq.dwell_s
    per_point_s = dwell_s + auto_sweep_time_s(acq.span_hz, acq.rbw_hz, acq.vbw_hz,
                                              acq.sweep_points)
    motion_s = motion_time_s(motions)
    n = len(motions)
    return {
        "scenario": scenario.name,
        "points": n,
        "reachable": len(reachable),
        "coverage": len(reachable) / n if n else 0.0,
        "ik_median_ms": percentile(ik_ms, 50),
        "planning_median_ms": percentile(planning_ms, 50),
        "planning_p95_ms": percentile(planning_ms, 95),
        "path_length_rad_mean": float(np.mean([m.plan.path_length_rad for m in reachable]))
        if reachable else None,
        "home_fallbacks": sum(m.plan.home_fallback for m in reachable),
        "estimated_lab_s": motion_s + len(reachable) * per_point_s,
        "motion_s": motion_s,
        "serpentine_motion_s": motion_s,
        "unreachable": [_unreachable(scenario, m) for m in motions if not m.reachable],
        "sampling": sampling_adequacy(scenario).to_json_dict(),
    }


def _unreachable(scenario: Scenario, m: PointMotion) -> dict:
    out = {"index": m.point.index, "phi_deg": m.point.phi_deg, "theta_deg": m.point.theta_deg,
           "radius_m": m.point.radius_m, "reason": m.reason}
    if len(scenario.grid.polarizations) > 1:  # one entry per measurement that cannot be made
        out["polarization"] = m.point.polarization
    return out


def plan(scenario: Scenario, *, planner: str | None = None, seed: int | None = 0,
         progress: Callable[[int, int], None] | None = None,
         motion_planner: MotionPlanner | None = None) -> dict:
    """IK + planning for every point of ``scenario`` (no measurement): the ``plan --json`` keys.
    The scenario's pattern files are read first, so a plan refuses what a run would."""
    from raptar_twin.cell.collision import check_cell_geometry
    from raptar_twin.rf.model import check_pattern_files

    check_pattern_files(scenario.rf, scenario.base_dir)
    check_cell_geometry(scenario)
    mp = motion_planner or MotionPlanner(scenario, planner=planner, seed=seed)
    summary = summarize(scenario, plan_motions(scenario, progress=progress, motion_planner=mp))
    if scenario.grid.order != "serpentine":
        serpentine = plan_motions(scenario, motion_planner=mp, points=serpentine_points(scenario))
        summary["serpentine_motion_s"] = motion_time_s(serpentine)
    return summary


def motion_time_s(motions: Sequence[PointMotion]) -> float:
    """Sum of the timed trajectories of the reachable points."""
    return sum(m.trajectory.duration_s for m in motions if m.reachable)


