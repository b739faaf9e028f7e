"""The unchanged scan controller driving franky-sim through FrankaRobot, with the virtual PXA.

Backends come from ``build_bench`` and the run from ``run_campaign``, exactly as
``raptar-twin run SCENARIO --robot franka://HOST`` builds and runs them: the virtual PXA's pose
source is the *measured* FR3 state through the twin's kinematics (MeasuredPoseSource: the
motion-rehearsal mode) and the live safety shadow watches every poll. The second test pulls the
plug on the robot mid-motion and resumes the journal against a fresh server.
"""

from __future__ import annotations

import numpy as np
import pytest

from raptar_twin.arm import get_profile
from raptar_twin.backends.campaign_backends import build_bench
from raptar_twin.backends.franka import FRANKY_JOINT_TOLERANCE_RAD
from raptar_twin.backends.protocols import ScanObserverBase
from raptar_twin.campaign.journal import Journal
from raptar_twin.campaign.run import run_campaign
from raptar_twin.campaign.rundir import reference_powers
from raptar_twin.errors import RobotFault
from raptar_twin.motion.point_motion import MotionPlanner
from raptar_twin.scenario.grid import scan_points
from raptar_twin.scenario.spec import parse_scenario

pytestmark = pytest.mark.slow  # whole campaigns; `-m 'not slow'` is the fast set

KILL_AT = 4  # the server dies during the motion to the 5th point
KILL_AFTER_POLLS = 20  # ... this many 5 ms shadow polls into it
# Table IV 8 cm / 20 deg rings with three azimuths each (12 points, every theta ring), on an FR3.
# The lab's 5 % scaling would make the test minutes long; the path is the same at 30 %.
HIL_SCENARIO = """
name = "hil_fr3_8cm"
description = "Table IV 8 cm rings, 120 deg azimuth steps, on franky-sim's FR3"

[grid]
order = "serpentine"

[[grid.shells]]
radius_m = 0.08
dphi_deg = 120
theta_deg = [0, 20, 40, 60]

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
    path = tmp_path / "hil_fr3.toml"
    path.write_text(HIL_SCENARIO)
    return parse_scenario(HIL_SCENARIO, str(path))


class _Goals(ScanObserverBase):
    """Observer: what the planner decided for every point (to compare with what was executed)."""

    def __init__(self) -> None:
        self.goals: dict[int, np.ndarray] = {}

    def on_point(self, record, motion) -> None:
        if motion is not None and motion.reachable:
            self.goals[record.index] = motion.q_goal_rad


def test_points_plan_inside_the_fr3_limits(scenario):
    """The HIL points are reachable for an FR3 (its joint box differs from the Panda's)."""
    planner = MotionPlanner(scenario, seed=0)
    profile = get_profile("fr3")
    q = planner.home_q
    points = scan_points(scenario.grid)
    assert len(points) == 12 and len({p.theta_deg for p in points}) == 4
    for point in points:
        motion = planner.plan_point(point, q)
        assert motion.reachable, motion.reason
        assert profile.contains(motion.q_goal_rad)
        assert np.all(np.asarray(motion.trajectory.q_rad) >= profile.q_min_rad)
        assert np.all(np.asarray(motion.trajectory.q_rad) <= profile.q_max_rad)
        q = motion.q_goal_rad


def test_scan_on_franky_sim_matches_the_plan(scenario, franky_sim_factory, tmp_path):
    sim = franky_sim_factory(scenario.robot.home_q_rad)
    goals = _Goals()
    with build_bench(scenario, robot=sim.url) as bench:
        run = run_campaign(scenario, bench, out=tmp_path / "run", observers=[goals],
                           progress=False)
        executions_checked = bench.robot.shadow.cycles
        poll_period_s = bench.robot.poll_period_s
        fk = {r.index: bench.pose_source.probe_pose(r.q_rad)[:3, 3] for r in run.records}
    assert run.completeness.complete, run.completeness.summary()
    assert run.meta["backends"]["clock"] == "WallClock"
    records = {r.index: r for r in run.records}
    assert sorted(records) == [p.index for p in scan_points(scenario.grid)]
    assert all(r.status == "measured" and r.valid for r in records.values())
    # Executed joint positions (measured after settling) match the planned goals.
    errors = [np.max(np.abs(np.array(records[i].q_rad) - goals.goals[i])) for i in records]
    assert max(errors) <= FRANKY_JOINT_TOLERANCE_RAD, max(errors)
    # The shadow checked the arm throughout (>= one poll per 5 ms of every motion).
    motion_s = sum(r.motion_s for r in records.values())
    assert executions_checked >= 0.5 * motion_s / poll_period_s
    # The virtual PXA followed the measured arm: true probe positions are FK of the measured q ...
    for r in records.values():
        np.testing.assert_allclose(r.probe_position_true_m, fk[r.index], atol=1e-4)
    # ... and the powers it reported are the RF model's at those points.
    reference = reference_powers(scenario)
    mae = np.mean([abs(r.power_dbm - reference[r.index]) for r in records.values()])
    assert mae <= REFERENCE_MAE_DB_MAX


class _PullThePlug(ScanObserverBase):
    """Shadow listener: kills the robot server a few polls into the motion of one point."""

    def __init__(self, sim, index: int) -> None:
        self.sim, self.index, self.armed, self.polls = sim, index, False, 0

    def on_point_start(self, point) -> None:
        self.armed = point.index == self.index

    def __call__(self, q) -> None:
        if self.armed:
            self.polls += 1
            if self.polls == KILL_AFTER_POLLS:
                self.sim.kill()


def test_robot_lost_mid_motion_then_the_journal_resumes(scenario, franky_sim_factory, tmp_path):
    points = scan_points(scenario.grid)
    run_dir = tmp_path / "run"
    sim = franky_sim_factory(scenario.robot.home_q_rad)
    lost = points[KILL_AT].index
    plug = _PullThePlug(sim, lost)
    with build_bench(scenario, robot=sim.url) as bench:
        bench.robot.shadow.listener = plug  # sees every shadow poll of the measured arm
        with pytest.raises(RobotFault) as info:
            run_campaign(scenario, bench, out=run_dir, observers=[plug], progress=False)
        q_stopped = bench.robot.shadow.last_q_rad  # where the arm was last seen
    assert not sim.running
    message = str(info.value)
    assert f"point {lost}" in message and sim.host in message and "\n" not in message
    assert str(run_dir) in message  # the run to resume is named

    state = Journal.resume(run_dir, scenario.hash)
    state.journal.close()
    assert state.done_indices == frozenset(p.index for p in points[:KILL_AT])
    assert state.dropped_bytes == 0

    # Lab: the robot comes back where it stopped; the same scan continues from the journal.
    sim2 = franky_sim_factory(q_stopped)
    goals = _Goals()
    with build_bench(scenario, robot=sim2.url) as bench:
        run = run_campaign(scenario, bench, out=run_dir, resume=True, observers=[goals],
                           progress=False)
    assert run.completeness.complete, run.completeness.summary()
    measured = [r for r in run.records if r.status != "fault"]
    assert sorted(r.index for r in measured) == [p.index for p in points]  # each once
    faults = [r for r in run.records if r.status == "fault"]
    assert [r.index for r in faults] == [lost] and sim.host in faults[0].reason  # journaled
    for i, goal in goals.goals.items():
        q = next(r.q_rad for r in measured if r.index == i)
        assert np.max(np.abs(np.array(q) - goal)) <= FRANKY_JOINT_TOLERANCE_RAD
    assert min(goals.goals) == lost  # the resumed run started at the lost point
