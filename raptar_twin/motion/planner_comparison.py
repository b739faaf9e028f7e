"""Table III analogue: every planner on the same target sets in the same scene.

Target set per scenario: the admissible IK goal of every scan point (least motion, chained in
scan order from home, as a run would choose them), each planned from the previous goal. The
straight-line shortcut is disabled here so each planner really plans every motion: the
benchmark measures the planners, not the shortcut.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from raptar_twin.errors import PlanningFailure
from raptar_twin.motion.point_motion import MotionPlanner
from raptar_twin.motion.joint_planner import JointSpacePlanner, PlannerSettings
from raptar_twin.scenario.grid import scan_points
from raptar_twin.scenario.spec import Scenario


@dataclass(frozen=True)
class PlannerRow:
    planner: str
    time_mean_s: float | None
    time_median_s: float | None
    success_rate: float
    path_length_rad_mean: float | None
    problems: int

    def to_json_dict(self) -> dict:
        return {"planner": self.planner, "time_mean_s": self.time_mean_s,
                "time_median_s": self.time_median_s, "success_rate": self.success_rate,
                "path_length_rad_mean": self.path_length_rad_mean, "problems": self.problems}


def target_pairs(scenario: Scenario, motion_planner: MotionPlanner,
                 max_points: int | None = None) -> list[tuple[np.ndarray, np.ndarray]]:
    """(start, goal) joint pairs: consecutive admissible IK goals in scan order from home."""
    q = motion_planner.home_q
    pairs = []
    for point in scan_points(scenario.grid)[:max_points]:
        ik = motion_planner.ik.solve(motion_planner.target(point), q)
        if ik.best is None:
            continue
        goal = np.array(ik.best.q_rad)
        pairs.append((q, goal))
        q = goal
    return pairs


def bench_planners(scenarios: list[Scenario], planners: list[str], *, timeout_s: float = 2.0,
                   seed: int = 0, max_points: int | None = None) -> list[PlannerRow]:
    problems = []
    for scenario in scenarios:
        mp = MotionPlanner(scenario, seed=seed)
        problems.extend((mp, a, b) for a, b in target_pairs(scenario, mp, max_points))
    rows = []
    for name in planners:
        times, lengths, ok = [], [], 0
        for mp, q_a, q_b in problems:
            planner = JointSpacePlanner(mp.profile, mp.checker.is_free,
                                        PlannerSettings(planner=name, timeout_s=timeout_s,
                                                        seed=seed),
                                        probe_position=mp.probe_position,
                                        edge_certifier=mp.checker.certify_edge)
            t0 = time.perf_counter()
            try:
                result = planner.plan(q_a, q_b, straight_line_first=False)
            except PlanningFailure:
                times.append(time.perf_counter() - t0)
                continue
            times.append(time.perf_counter() - t0)
            lengths.append(result.path_length_rad)
            ok += 1
        n = len(problems)
        rows.append(PlannerRow(name, float(np.mean(times)) if times else None,
                               float(np.median(times)) if times else None,
                               ok / n if n else 0.0,
                               float(np.mean(lengths)) if lengths else None, n))
    return rows
