"""FrankaRobot's pure parts, no server: URL parsing, limit checks, path bookkeeping, segment limits."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from ruckig import InputParameter, Ruckig, Trajectory

from raptar_twin.arm import FR3, HOME_Q_RAD, PANDA
from raptar_twin.backends.franka import FCI_COMMAND_PORT, model_info_from_urdf, parse_franka_url
from raptar_twin.backends.franka_motion import (
    OFF_PATH_MAX_RAD,
    SEGMENT_LIMIT_FLOOR,
    check_joint_limits,
    planned_rest_points,
    remaining_rest_points,
    segment_limits,
)
from raptar_twin.errors import RobotFault, ScenarioError
from raptar_twin.motion.trajectory import time_parameterize

# franky's own maxima (libfranka's Panda limits), as franky 2.0 reports them for any arm.
FRANKY_CAPS = (np.array([2.175, 2.175, 2.175, 2.175, 2.61, 2.61, 2.61]),
               np.array([15.0, 7.5, 10.0, 12.5, 15.0, 20.0, 20.0]),
               np.array([7500.0, 3750.0, 5000.0, 6250.0, 7500.0, 10000.0, 10000.0]))
STRAIGHT_TOL_RAD = 1e-9  # proportional limits: the multi-DoF profile is the line, to rounding
SAMPLE_DT_S = 0.001


def test_url_host_and_default_port():
    assert parse_franka_url("franka://172.16.0.2").host == "172.16.0.2"
    assert parse_franka_url(f"franka://robot.lab:{FCI_COMMAND_PORT}").host == "robot.lab"
    assert parse_franka_url("franka://172.16.0.2").url == "franka://172.16.0.2"


@pytest.mark.parametrize("url", ["franka://10.0.0.2:5000", "http://10.0.0.2", "franka://",
                                 "10.0.0.2", "franka://10.0.0.2/path"])
def test_url_errors_name_the_field(url):
    with pytest.raises(ScenarioError) as info:
        parse_franka_url(url)
    assert info.value.field == "robot"
    assert "\n" not in str(info.value)


def test_other_port_is_rejected_with_the_reason():
    with pytest.raises(ScenarioError, match="always connects to port 1337"):
        parse_franka_url("franka://10.0.0.2:1338")


def test_limit_check_names_the_joint_for_fr3_but_not_panda():
    # joint6 = 0.3 rad is inside the Panda's range (-0.0175..3.7525) but below the FR3's 0.5445.
    q0 = np.array(HOME_Q_RAD)
    q1 = q0.copy()
    q1[5] = 0.3
    traj = time_parameterize(np.array([q0, q1]), PANDA, 0.2)
    check_joint_limits(PANDA, traj)  # fine for a Panda
    with pytest.raises(RobotFault, match=r"joint6 = 0\.54\d\d rad .* outside the fr3 range"):
        check_joint_limits(FR3, traj)  # the first sample past the limit is named


def test_rest_points_are_the_planned_waypoints():
    w = np.array([HOME_Q_RAD, np.add(HOME_Q_RAD, 0.1), np.add(HOME_Q_RAD, [0.2, 0, 0, -0.1, 0, 0, 0])])
    traj = time_parameterize(w, FR3, 0.2)
    np.testing.assert_allclose(planned_rest_points(traj), w, atol=1e-12)


class TestRemainingRestPoints:
    w = np.array([[0.0] * 7, [1.0] + [0.0] * 6, [1.0, 1.0] + [0.0] * 5])

    def test_midway_on_the_second_segment(self):
        rest = remaining_rest_points(self.w, np.array([1.0, 0.4] + [0.0] * 5))
        np.testing.assert_array_equal(rest, self.w[2:])

    def test_at_a_rest_point_continues_with_the_next(self):
        rest = remaining_rest_points(self.w, self.w[1])
        np.testing.assert_array_equal(rest, self.w[2:])

    def test_before_the_start_keeps_the_whole_path(self):
        rest = remaining_rest_points(self.w, self.w[0])
        np.testing.assert_array_equal(rest, self.w[1:])

    def test_at_the_goal_nothing_remains(self):
        assert remaining_rest_points(self.w, self.w[2]).shape == (0, 7)

    def test_off_the_path_refuses(self):
        q = np.array([0.5, 0.0, 2 * OFF_PATH_MAX_RAD] + [0.0] * 4)
        with pytest.raises(RobotFault, match="off the planned path"):
            remaining_rest_points(self.w, q)


def _ruckig_max_deviation(start, target, limits, scaling) -> float:
    """Max distance from the line of ruckig's (default, time-synchronized) 7-DoF rest-to-rest
    profile: the same generator franky runs for a JointWaypointMotion."""
    inp = InputParameter(7)
    inp.current_position, inp.target_position = list(start), list(target)
    inp.current_velocity = inp.current_acceleration = [0.0] * 7
    inp.target_velocity = inp.target_acceleration = [0.0] * 7
    v, a, j = (np.asarray(x) * scaling for x in limits)
    inp.max_velocity, inp.max_acceleration, inp.max_jerk = list(v), list(a), list(j)
    traj = Trajectory(7)
    Ruckig(7).calculate(inp, traj)
    d = np.asarray(target) - np.asarray(start)
    worst = 0.0
    for t in np.arange(0.0, traj.duration, SAMPLE_DT_S):
        q = np.asarray(traj.at_time(t)[0])
        s = float(np.clip((q - start) @ d / (d @ d), 0.0, 1.0))
        worst = max(worst, float(np.max(np.abs(q - (start + s * d)))))
    return worst


def test_proportional_segment_limits_keep_the_move_straight():
    rng = np.random.default_rng(7)
    for _ in range(5):
        start = np.array(HOME_Q_RAD)
        target = start + rng.uniform(-0.3, 0.3, 7)
        limits = segment_limits(FR3, FRANKY_CAPS, start, target)
        uniform = tuple(np.minimum(np.asarray(p), c) for p, c in zip(
            (FR3.dq_max_rad_s, FR3.ddq_max_rad_s2, FR3.dddq_max_rad_s3), FRANKY_CAPS))
        assert _ruckig_max_deviation(start, target, limits, 0.1) < STRAIGHT_TOL_RAD
        # Without them, franky's time-synchronized profile leaves the validated edge.
        assert _ruckig_max_deviation(start, target, uniform, 0.1) > 1e-3


def test_segment_limits_respect_profile_caps_and_floor():
    start = np.array(HOME_Q_RAD)
    target = start + np.array([0.4, 0.0, 1e-6, -0.2, 0.1, 0.05, 0.3])
    for limit, values, cap in zip(segment_limits(FR3, FRANKY_CAPS, start, target),
                                  (FR3.dq_max_rad_s, FR3.ddq_max_rad_s2, FR3.dddq_max_rad_s3),
                                  FRANKY_CAPS):
        full = np.minimum(values, cap)
        assert np.all(limit <= full)
        assert np.all(limit >= SEGMENT_LIMIT_FLOOR * full - 1e-12)
        assert np.isclose(limit, full).any()  # the limiting joint gets its full limit


def test_model_info_from_franky_sim_urdf():
    franky_sim = pytest.importorskip("franky_sim")
    urdf = (Path(franky_sim.__file__).parent / "assets" / "fr3_clean.urdf").read_text()
    info = model_info_from_urdf(urdf)
    assert info.name == "fr3"
    # The FR3 datasheet box (the profile) lies inside the URDF's mechanical ranges ...
    assert np.all(np.array(FR3.q_min_rad) >= info.q_min_rad)
    assert np.all(np.array(FR3.q_max_rad) <= info.q_max_rad)
    # ... the Panda's does not (joint6 lower limit -0.0175 < 0.4398): a wrong profile shows.
    assert not np.all(np.array(PANDA.q_min_rad) >= info.q_min_rad)
