"""FrankaRobot against franky-sim (a real libfranka server on loopback): motion, settling, faults."""

from __future__ import annotations

import random
import threading
import time

import numpy as np
import pytest

from raptar_twin.arm import FR3, HOME_Q_RAD
from raptar_twin.backends.campaign_backends import connect_franka
from raptar_twin.backends.clock import SimClock
from raptar_twin.backends.franka import (
    FRANKY_JOINT_TOLERANCE_RAD,
    FrankaRobot,
    remaining_rest_points,
)
from raptar_twin.backends.protocols import RobotBackend
from raptar_twin.errors import RobotFault
from raptar_twin.motion.trajectory import time_parameterize
from raptar_twin.scenario.loader import load_scenario
from tests.conftest import scenario_path
from tests.hil.conftest import random_loopback_host

SCALING = 0.2
# The measured arm stays this close to the planned straight edges while moving (franky's command
# is on the edge to ~1e-3 rad; franky-sim's tracking lag runs along it).
PATH_TOL_RAD = 5e-3
CONNECT_TIMEOUT_S = 2.0
# libfranka notices a vanished server after its 1 s UDP receive timeout; recovery then fails fast.
LOST_LINK_BOUND_S = 5.0
SAMPLE_PERIOD_S = 0.005


def _path(q0: np.ndarray) -> np.ndarray:
    """Three straight edges from q0, inside the FR3 box, joint 4 staying well below its limit."""
    return np.array([q0, q0 + [0.15, 0.10, -0.05, 0.12, 0.0, 0.10, 0.25],
                     q0 + [0.25, 0.0, 0.05, 0.05, 0.10, -0.05, -0.10],
                     q0 + [0.10, -0.05, 0.0, 0.0, 0.0, 0.0, 0.0]])


def _distance_to_polyline(q: np.ndarray, w: np.ndarray) -> float:
    best = np.inf
    for a, b in zip(w[:-1], w[1:]):
        d = b - a
        s = float(np.clip((q - a) @ d / (d @ d), 0.0, 1.0)) if d @ d > 0.0 else 0.0
        best = min(best, float(np.max(np.abs(q - (a + s * d)))))
    return best


class _Sampler(threading.Thread):
    """Reads the measured joints while a motion runs (as an observer in the lab would)."""

    def __init__(self, robot: FrankaRobot) -> None:
        super().__init__(daemon=True)
        self.robot, self.samples, self.done = robot, [], threading.Event()

    def run(self) -> None:
        while not self.done.is_set():
            try:
                self.samples.append(self.robot.joint_positions())
            except RobotFault:
                return
            time.sleep(SAMPLE_PERIOD_S)

    def __enter__(self):
        self.start()
        return self

    def __exit__(self, *exc):
        self.done.set()
        self.join(2.0)


@pytest.fixture
def sim(franky_sim_factory):
    return franky_sim_factory(HOME_Q_RAD)


@pytest.fixture
def robot(sim):
    r = FrankaRobot(sim.host, FR3, SCALING)
    yield r
    r.close()


def test_nothing_listening_is_a_one_line_fault_within_the_timeout():
    host = random_loopback_host(random.Random(time.monotonic_ns()))
    t0 = time.monotonic()
    with pytest.raises(RobotFault) as info:
        FrankaRobot(host, FR3, SCALING, connect_timeout_s=CONNECT_TIMEOUT_S)
    assert time.monotonic() - t0 < CONNECT_TIMEOUT_S
    message = str(info.value)
    assert host in message and "\n" not in message and "1337" in message


def test_connects_and_reports_the_arm(robot):
    assert isinstance(robot, RobotBackend)
    np.testing.assert_allclose(robot.joint_positions(), HOME_Q_RAD, atol=FRANKY_JOINT_TOLERANCE_RAD)
    assert np.max(np.abs(robot.joint_velocities())) < robot.settle_speed_rad_s
    info = robot.model_info()
    assert info.name == "fr3" and info.q_min_rad is not None
    assert robot.franky_robot.relative_dynamics_factor.velocity == pytest.approx(SCALING)


def test_cli_constructor_takes_profile_scaling_and_shadow_from_the_scenario(sim, tmp_path):
    path = tmp_path / "fr3.toml"
    path.write_text(scenario_path("table4_8cm_20deg").read_text()
                    + '\n[robot]\nprofile = "fr3"\nscaling = 0.1\n')
    scenario = load_scenario(path)
    robot = connect_franka(sim.url, scenario)
    try:
        assert robot.host == sim.host and robot.profile is FR3 and robot.scaling == 0.1
        assert robot.shadow is not None
        assert robot.shadow.min_clearance_m == scenario.robot.safety_clearance_m
        robot.wait_settled()  # the shadow checks the arm while it stands at home: clear
        assert robot.shadow.cycles > 0
    finally:
        robot.close()


def test_executes_the_planned_rest_points_on_straight_edges(robot):
    w = _path(robot.joint_positions())
    traj = time_parameterize(w, FR3, SCALING)
    with _Sampler(robot) as sampler:
        execution = robot.execute(traj)
        settle_s = robot.wait_settled()
    assert execution.waypoints == 3 and not execution.retried
    assert settle_s > 0.0
    q = robot.joint_positions()
    assert np.max(np.abs(q - w[-1])) <= FRANKY_JOINT_TOLERANCE_RAD
    samples = np.array(sampler.samples)
    assert len(samples) > 50  # the motion lasted and was observed throughout
    deviation = max(_distance_to_polyline(s, w) for s in samples)
    assert deviation <= PATH_TOL_RAD
    # it really went through the middle rest points, not just to the goal: the sampled trace,
    # joined sample to sample, passes within ten franky tolerances of each (joined, because a
    # sampler thread starved by a loaded machine can miss the instant the arm stands there)
    for rest in w[1:3]:
        assert _distance_to_polyline(rest, samples) < 10 * FRANKY_JOINT_TOLERANCE_RAD


def test_out_of_limit_trajectory_is_refused_before_anything_moves(robot):
    q0 = robot.joint_positions()
    bad = q0.copy()
    bad[5] = 0.3  # inside the Panda's joint6 range, below the FR3's 0.5445 rad
    traj = time_parameterize(np.array([q0, bad]), FR3, SCALING)
    with pytest.raises(RobotFault, match="joint6 .* outside the fr3 range"):
        robot.execute(traj)
    time.sleep(0.2)
    np.testing.assert_allclose(robot.joint_positions(), q0, atol=FRANKY_JOINT_TOLERANCE_RAD)


def test_aborted_motion_is_recovered_and_the_rest_retried_once(robot):
    w = _path(robot.joint_positions())
    traj = time_parameterize(w, FR3, SCALING)
    # A libfranka abort mid-motion (what a reflex does): franky preempts the motion with a
    # ControlException in its control thread.
    timer = threading.Timer(0.4, robot.franky_robot.stop)
    timer.start()
    try:
        execution = robot.execute(traj)
    finally:
        timer.cancel()
    robot.wait_settled()
    assert execution.retried
    assert np.max(np.abs(robot.joint_positions() - w[-1])) <= FRANKY_JOINT_TOLERANCE_RAD


def test_an_operator_stop_is_final(robot):
    w = _path(robot.joint_positions())
    traj = time_parameterize(w, FR3, SCALING)
    timer = threading.Timer(0.4, robot.stop)
    timer.start()
    try:
        with pytest.raises(RobotFault, match="stopped on request"):
            robot.execute(traj)
    finally:
        timer.cancel()
    q = robot.joint_positions()
    assert np.max(np.abs(q - w[-1])) > 0.05  # it did not carry on to the goal
    remaining_rest_points(w, q)  # ... and stopped on the planned path


def test_server_vanishing_mid_motion_is_a_robot_fault(sim, robot):
    w = _path(robot.joint_positions())
    traj = time_parameterize(w, FR3, SCALING)
    timer = threading.Timer(0.4, sim.kill)
    timer.start()
    t_kill = time.monotonic() + 0.4
    try:
        with pytest.raises(RobotFault) as info:
            robot.execute(traj)
    finally:
        timer.cancel()
    assert time.monotonic() - t_kill < LOST_LINK_BOUND_S
    message = str(info.value)
    assert sim.host in message and "\n" not in message
    assert "recovery failed" in message
    with pytest.raises(RobotFault):
        robot.joint_positions()


def test_a_simulated_run_clock_is_advanced_by_the_real_durations(sim):
    clock = SimClock(100.0)
    robot = FrankaRobot(sim.host, FR3, SCALING, clock=clock)
    try:
        w = _path(robot.joint_positions())[:2]
        execution = robot.execute(time_parameterize(w, FR3, SCALING))
        after_motion = clock.now_s()
        settle_s = robot.wait_settled()
    finally:
        robot.close()
    assert after_motion == pytest.approx(100.0 + execution.duration_s)
    assert clock.now_s() == pytest.approx(after_motion + settle_s)
