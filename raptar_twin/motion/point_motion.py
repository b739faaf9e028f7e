"""Algorithm 1 per scan point: IK candidates -> admissible goals -> collision-free plan -> timing.

The same object serves the offline ``plan`` command and the online scan loop, so a dry plan and
a run make identical choices for the same scene and seed.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from raptar_twin.arm import RobotProfile, get_profile
from raptar_twin.cell.collision import CollisionChecker
from raptar_twin.cell.scene import Scene, nominal_scene
from raptar_twin.errors import PlanningFailure
from raptar_twin.geometry import probe_pose
from raptar_twin.motion.ik import IKResult, IKSolver
from raptar_twin.motion.joint_planner import (
    JointSpacePlanner,
    PlannerSettings,
    PlanResult,
    plan_with_fallback,
)
from raptar_twin.motion.trajectory import TimedTrajectory, time_parameterize
from raptar_twin.scenario.grid import ScanPoint, sphere_centre_transform
from raptar_twin.scenario.spec import Scenario


@dataclass(frozen=True)
class PointMotion:
    """What Algorithm 1 decided for one scan point."""

    point: ScanPoint
    T_world_probe: np.ndarray  # nominal probe target
    ik: IKResult
    plan: PlanResult | None
    trajectory: TimedTrajectory | None
    reason: str | None  # why the point is unreachable

    @property
    def reachable(self) -> bool:
        return self.plan is not None

    @property
    def q_goal_rad(self) -> np.ndarray | None:
        return None if self.plan is None else np.array(self.plan.waypoints_rad[-1])


class MotionPlanner:
    """IK + planning + time parameterization on the nominal scene of a scenario."""

    def __init__(self, scenario: Scenario, scene: Scene | None = None, *,
                 planner: str | None = None, seed: int | None = 0,
                 profile: RobotProfile | None = None) -> None:
        self.scenario = scenario
        self.scene = scene if scene is not None else nominal_scene(scenario.rig)
        self.profile = profile if profile is not None else get_profile(scenario.robot.profile)
        self.checker = CollisionChecker(self.scene, scenario.ik.min_clearance_m)
        self.home_q = np.array(scenario.robot.home_q_rad, dtype=float)
        self.ik = IKSolver(self.checker, self.profile, scenario.ik, home_q_rad=self.home_q)
        self.T_centre = sphere_centre_transform(scenario)
        self.planner = JointSpacePlanner(
            self.profile,
            self.checker.is_free,
            PlannerSettings(planner=planner or scenario.planning.planner,
                            timeout_s=scenario.planning.timeout_s, seed=seed),
            probe_position=self.probe_position,
            edge_certifier=self.checker.certify_edge,
        )

    def probe_position(self, q: np.ndarray) -> np.ndarray:
        return self.scene.fk(q)[1][:3, 3]

    def target(self, point: ScanPoint) -> np.ndarray:
        return probe_pose(self.T_centre, point.phi_deg, point.theta_deg, point.radius_m,
                          point.roll_deg)

    def plan_point(self, point: ScanPoint, q_start) -> PointMotion:
        q_start = np.asarray(q_start, dtype=float)
        T = self.target(point)
        ik = self.ik.solve(T, q_start)
        if not ik.admissible:
            return PointMotion(point, T, ik, None, None, _for_roll(point, ik.reason))
        failures = []
        for goal in ik.admissible:
            try:
                plan = plan_with_fallback(self.planner, q_start, np.array(goal.q_rad), self.home_q)
            except PlanningFailure as exc:
                failures.append(str(exc))
                continue
            trajectory = time_parameterize(plan.waypoints_rad, self.profile,
                                           scaling=self.scenario.robot.scaling)
            return PointMotion(point, T, ik, plan, trajectory, None)
        return PointMotion(point, T, ik, None, None, _for_roll(
            point, f"planning failed for {len(failures)} admissible goals: {failures[0]}"))

    def plan_to(self, q_start, q_goal) -> tuple[PlanResult, TimedTrajectory]:
        """A plain joint-space move (e.g. back home at the end of a scan)."""
        plan = plan_with_fallback(self.planner, np.asarray(q_start, float),
                                  np.asarray(q_goal, float), self.home_q)
        return plan, time_parameterize(plan.waypoints_rad, self.profile,
                                       scaling=self.scenario.robot.scaling)


def _for_roll(point: ScanPoint, reason: str | None) -> str | None:
    """An unreachable rolled pose says so: the same point may be reachable unrolled."""
    if reason is None or point.roll_deg == 0.0:
        return reason
    return f"{point.polarization} polarization (probe rolled {point.roll_deg:g} deg): {reason}"
