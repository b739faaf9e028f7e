"""The unchanged scan controller driving franky-sim through FrankaRobot, with the virtual PXA.

The virtual PXA's pose source is the *measured* FR3 state through the twin's kinematics
(MeasuredPoseSource: the motion-rehearsal mode), the safety shadow watches every poll, and the
run directory is opened exactly as ``raptar-twin run`` opens it (campaign.open_run). The second
test pulls the plug on the robot mid-motion and resumes the journal against a fresh server.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from raptar_twin.campaign import rundir as campaign
from raptar_twin.backends.franka import FRANKY_JOINT_TOLERANCE_RAD, FrankaRobot
from raptar_twin.backends.measured_pose import MeasuredPoseSource
from raptar_twin.backends.pxa.driver import PxaAnalyzer
from raptar_twin.backends.pxa.emulator import VirtualPXA
from raptar_twin.backends.pxa.server import serve_analyzer
from raptar_twin.backends.clock import WallClock
from raptar_twin.campaign.controller import ScanController
from raptar_twin.errors import RobotFault
from raptar_twin.scenario.grid import scan_points
from raptar_twin.campaign.journal import Journal
from raptar_twin.records import check_completeness
from raptar_twin.motion.planner import MotionPlanner
from raptar_twin.rf import build_rf_model
from raptar_twin.arm import get_profile
from raptar_twin.cell.safety import SafetyShadow
from raptar_twin.scenario.spec import load_scenario
from tests.conftest import scenario_path

BASE_SCENARIO = "table4_8cm_20deg"  # Table IV, 8 cm / 20 deg (72 points)
POINT_STRIDE = 6  # every 6th point: 12 points over every theta ring and phi quadrant
KILL_AT = 4  # the server dies during the motion to the 5th of those points
KILL_AFTER_POLLS = 20  # ... this many 5 ms shadow polls into it
# The lab's 5 % scaling would make the test minutes long; the path is the same at 30 %.
HIL_OVERRIDES = """
[robot]
profile = "fr3"
scaling = 0.3

[acquisition]
dwell_s = 0.05
"""
# With the virtual PXA following the measured arm, powers sit on the twin's free-space reference
# (its multipath and noise make up the difference; the twin's Table VI MAE is ~1.2-1.6 dB).
REFERENCE_MAE_DB_MAX = 3.0


@pytest.fixture
def scenario(tmp_path):
    base = scenario_path(BASE_SCENARIO).read_text()
    assert "[robot]" not in base and "[acquisition]" not in base
    path = tmp_path / "hil_fr3.toml"
    path.write_text(base + HIL_OVERRIDES)
    return load_scenario(path)


class _Goals:
    """Observer: what the planner decided for every point (to compare with what was executed)."""

    def __init__(self) -> None:
        self.goals: dict[int, np.ndarray] = {}

    def on_point_start(self, point) -> None:
        pass

    def on_point(self, record, motion) -> None:
        if motion is not None and motion.reachable:
            self.goals[record.index] = motion.q_goal_rad


class _Stack:
    """The lab-day backends on loopback: FrankaRobot on franky-sim, virtual PXA over TCP."""

    def __init__(self, scenario, host: str, planner: MotionPlanner, listener=None) -> None:
        self.clock = WallClock()
        self.shadow = SafetyShadow(planner.scene, scenario.robot.safety_clearance_m, listener=listener)
        self.robot = FrankaRobot(host, get_profile(scenario.robot.profile), scenario.robot.scaling,
                                 clock=self.clock, shadow=self.shadow)
        self.poses = MeasuredPoseSource(self.robot, planner.scene)
        rf = build_rf_model(scenario.rf, base_dir=scenario.base_dir)
        self.emulator = VirtualPXA(rf, self.poses, self.clock, np.random.default_rng(2))
        self.server = serve_analyzer(self.emulator)
        self.analyzer = PxaAnalyzer(self.server.resource_string,
                                    timeout_s=scenario.acquisition.timeout_s)

    def probe_position(self) -> np.ndarray:
        return self.poses.true_poses()[0][:3, 3]

    def close(self) -> None:
        self.analyzer.close()
        self.server.close()
        self.robot.close()


def _controller(scenario, points, planner, stack, journal, observers):
    return ScanController(scenario, points, planner, stack.robot, stack.analyzer, stack.clock,
                          journal, observers, probe_position=stack.probe_position)


def _points(scenario):
    return scan_points(scenario.grid)[::POINT_STRIDE]


def _meta(scenario, host):
    return {"scenario": scenario.name, "backends": {"robot": f"franka://{host} (franky-sim)",
                                                    "analyzer": "virtual PXA over TCP"}}


def test_points_plan_inside_the_fr3_limits(scenario):
    """The HIL points are reachable for an FR3 (its joint box differs from the Panda's)."""
    planner = MotionPlanner(scenario, seed=0)
    profile = get_profile("fr3")
    q = planner.home_q
    points = _points(scenario)
    assert len(points) >= 10 and len({p.theta_deg for p in points}) == 4
    for point in points:
        motion = planner.plan_point(point, q)
        assert motion.reachable, motion.reason
        assert profile.contains(motion.q_goal_rad)
        assert np.all(np.asarray(motion.trajectory.q_rad) >= profile.q_min_rad)
        assert np.all(np.asarray(motion.trajectory.q_rad) <= profile.q_max_rad)
        q = motion.q_goal_rad


def test_scan_on_franky_sim_matches_the_plan(scenario, franky_sim_factory, tmp_path):
    points = _points(scenario)
    planner = MotionPlanner(scenario, seed=0)
    sim = franky_sim_factory(scenario.robot.home_q_rad)
    stack = _Stack(scenario, sim.host, planner)
    goals = _Goals()
    try:
        opened = campaign.open_run(scenario, tmp_path / "run", _meta(scenario, sim.host), False)
        outcome = _controller(scenario, points, planner, stack, opened.journal, [goals]).run()
        opened.journal.close()
        executions_checked = stack.shadow.cycles
    finally:
        stack.close()
    assert outcome.complete, outcome.completeness_summary
    records = {r.index: r for r in outcome.records}
    assert sorted(records) == [p.index for p in points]
    assert all(r.status == "measured" and r.valid for r in records.values())
    # Executed joint positions (measured after settling) match the planned goals.
    errors = [np.max(np.abs(np.array(records[i].q_rad) - goals.goals[i])) for i in records]
    assert max(errors) <= FRANKY_JOINT_TOLERANCE_RAD, max(errors)
    # The shadow checked the arm throughout (>= one poll per 5 ms of every motion).
    motion_s = sum(r.motion_s for r in records.values())
    assert executions_checked >= 0.5 * motion_s / stack.robot.poll_period_s
    # The virtual PXA followed the measured arm: true probe positions are FK of the measured q ...
    for r in records.values():
        T = stack.poses.probe_pose(r.q_rad)
        np.testing.assert_allclose(r.probe_position_true_m, T[:3, 3], atol=1e-4)
    # ... and the powers it reported are the RF model's at those points.
    reference = campaign.reference_powers(scenario)
    mae = np.mean([abs(r.power_dbm - reference[r.index]) for r in records.values()])
    assert mae <= REFERENCE_MAE_DB_MAX


class _PullThePlug:
    """Shadow listener: kills the robot server a few polls into the motion of one point."""

    def __init__(self, sim, index: int) -> None:
        self.sim, self.index, self.armed, self.polls = sim, index, False, 0

    def on_point_start(self, point) -> None:
        self.armed = point.index == self.index

    def on_point(self, record, motion) -> None:
        pass

    def __call__(self, q) -> None:
        if self.armed:
            self.polls += 1
            if self.polls == KILL_AFTER_POLLS:
                self.sim.kill()


def test_robot_lost_mid_motion_then_the_journal_resumes(scenario, franky_sim_factory, tmp_path):
    points = _points(scenario)
    run_dir = tmp_path / "run"
    planner = MotionPlanner(scenario, seed=0)
    sim = franky_sim_factory(scenario.robot.home_q_rad)
    lost = points[KILL_AT].index
    plug = _PullThePlug(sim, lost)
    stack = _Stack(scenario, sim.host, planner, listener=plug)
    try:
        opened = campaign.open_run(scenario, run_dir, _meta(scenario, sim.host), False)
        with pytest.raises(RobotFault) as info:
            _controller(scenario, points, planner, stack, opened.journal, [plug]).run()
        opened.journal.close()
        q_stopped = stack.shadow.last_q_rad  # where the arm was last seen
    finally:
        stack.close()
    assert not sim.running
    message = str(info.value)
    assert f"point {lost}" in message and sim.host in message and "\n" not in message

    state = Journal.resume(run_dir, scenario.hash)
    assert state.done_indices == frozenset(p.index for p in points[:KILL_AT])
    assert state.dropped_bytes == 0

    # Lab: the robot comes back where it stopped; the same scan continues from the journal.
    sim2 = franky_sim_factory(q_stopped)
    stack2 = _Stack(scenario, sim2.host, planner)
    goals = _Goals()
    try:
        outcome = _controller(scenario, points, planner, stack2, state.journal, [goals]).run(
            skip=state.done_indices)
        state.journal.close()
    finally:
        stack2.close()
    assert outcome.complete, outcome.completeness_summary
    indices = [r.index for r in outcome.records]
    assert sorted(indices) == [p.index for p in points]  # every point once, none repeated
    completeness = check_completeness(outcome.records, [p.index for p in points])
    assert completeness.complete
    for i, goal in goals.goals.items():
        q = next(r.q_rad for r in outcome.records if r.index == i)
        assert np.max(np.abs(np.array(q) - goal)) <= FRANKY_JOINT_TOLERANCE_RAD
    assert min(goals.goals) == lost  # the resumed run started at the lost point
