"""Planning time per point over the Table IV targets in scan order .

Target (RRTConnect): median <= 10 ms and p95 <= 100 ms per point, where "planning" is
``plan_with_fallback`` (straight edge first, then OMPL + shortcutting + re-validation) from the
previous point's goal configuration to this point's chosen IK goal. IK and time
parameterization are timed separately so the planning figure is not diluted or inflated by
them. Published MoveIt figure for comparison: 0.45 s mean (Table III).

Usage: bench_planning.py [--planner NAME]
"""

from __future__ import annotations

import argparse
import time

import numpy as np
from _common import SCENARIOS, TABLE_IV, write_result

from raptar_twin.motion.planner import MotionPlanner
from raptar_twin.scenario.grid import scan_points
from raptar_twin.scenario.spec import load_scenario

TARGET_MEDIAN_MS = 10.0
TARGET_P95_MS = 100.0


def bench_scenario(name: str, planner: str) -> dict:
    scenario = load_scenario(SCENARIOS / f"{name}.toml")
    motion = MotionPlanner(scenario, planner=planner, seed=0)
    q = motion.home_q.copy()
    plan_ms, point_ms, traj_s = [], [], []
    straight = fallbacks = unreachable = 0
    first_reason = None
    lengths = []
    for point in scan_points(scenario.grid):
        t0 = time.perf_counter()
        result = motion.plan_point(point, q)
        point_ms.append((time.perf_counter() - t0) * 1e3)
        if not result.reachable:
            unreachable += 1
            first_reason = first_reason or result.reason
            continue
        plan_ms.append(result.plan.planning_time_s * 1e3)
        straight += result.plan.straight_line
        fallbacks += result.plan.home_fallback
        lengths.append(result.plan.path_length_rad)
        traj_s.append(result.trajectory.duration_s)
        q = result.q_goal_rad
    return {
        "points": len(point_ms),
        "planned": len(plan_ms),
        "unreachable": unreachable,
        "first_unreachable_reason": first_reason,
        "straight_line": straight,
        "home_fallbacks": fallbacks,
        "planning_median_ms": _stat(plan_ms, 50),
        "planning_p95_ms": _stat(plan_ms, 95),
        "planning_max_ms": _stat(plan_ms, 100),
        "ik_plan_traj_median_ms": _stat(point_ms, 50),
        "ik_plan_traj_p95_ms": _stat(point_ms, 95),
        "path_length_rad_mean": float(np.mean(lengths)) if lengths else None,
        "motion_s_total": float(np.sum(traj_s)),
        "_planning_ms": plan_ms,
    }


def _stat(values, percentile: float) -> float | None:
    """Percentile of a list, None when empty (e.g. every point unreachable)."""
    return float(np.percentile(values, percentile)) if len(values) else None


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--planner", default="RRTConnect")
    args = parser.parse_args()
    per = {name: bench_scenario(name, args.planner) for name in TABLE_IV}
    all_ms = [ms for v in per.values() for ms in v.pop("_planning_ms")]
    median, p95 = _stat(all_ms, 50), _stat(all_ms, 95)
    write_result("bench_planning", {
        "planner": args.planner,
        "scenarios": per,
        "points": int(sum(v["points"] for v in per.values())),
        "planned": len(all_ms),
        "planning_median_ms": median,
        "planning_p95_ms": p95,
        "target_median_ms": TARGET_MEDIAN_MS,
        "target_p95_ms": TARGET_P95_MS,
        "meets_target": (median is not None and median <= TARGET_MEDIAN_MS
                         and p95 <= TARGET_P95_MS),
    })


if __name__ == "__main__":
    main()
