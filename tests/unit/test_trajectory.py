"""trajectory.py: ruckig rest-to-rest parameterization, checked numerically on the samples."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from raptar_twin.arm import PANDA
from raptar_twin.motion.trajectory import (
    TimedTrajectory,
    scaled_limits,
    time_parameterize,
)

LIMIT_REL_TOL = 1e-6  # ruckig reaches the limits up to float round-off
ON_LINE_TOL_RAD = 1e-9
DT_S = 0.001

HOME = np.array([0.15, -0.16, 0.22, -2.41, 0.10, 2.25, 0.6])
# Franka's datasheet ("Robot and interface specifications", Panda), written here independently of
# raptar_twin.arm so that a wrong profile or an unscaled limit cannot hide behind itself.
DATASHEET_DQ_RAD_S = np.array([2.175, 2.175, 2.175, 2.175, 2.61, 2.61, 2.61])
DATASHEET_DDQ_RAD_S2 = np.array([15.0, 7.5, 10.0, 12.5, 15.0, 20.0, 20.0])
DATASHEET_DDDQ_RAD_S3 = np.array([7500.0, 3750.0, 5000.0, 6250.0, 7500.0, 10000.0, 10000.0])


def random_waypoints(seed: int, n: int = 5) -> np.ndarray:
    """Random in-limits waypoints, plus one repeated waypoint and one single-joint move."""
    rng = np.random.default_rng(seed)
    lo, hi = np.array(PANDA.q_min_rad), np.array(PANDA.q_max_rad)
    w = lo + (hi - lo) * rng.uniform(0.1, 0.9, size=(n, 7))
    single = w[-1].copy()
    single[6] += 0.3 * (1 if single[6] < 0 else -1)
    return np.vstack([w[:2], w[1], w[2:], single])


@pytest.mark.parametrize("scaling", [0.05, 0.1, 1.0])
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_sampled_trajectory_never_exceeds_the_scaled_limits(seed, scaling):
    traj = time_parameterize(random_waypoints(seed), PANDA, scaling=scaling, dt_s=DT_S)
    v, a, j = (scaling * DATASHEET_DQ_RAD_S, scaling * DATASHEET_DDQ_RAD_S2,
               scaling * DATASHEET_DDDQ_RAD_S3)
    assert np.all(np.abs(traj.dq_rad_s) <= v * (1 + LIMIT_REL_TOL))
    assert np.all(np.abs(traj.ddq_rad_s2) <= a * (1 + LIMIT_REL_TOL))
    # Numerically, from the positions alone (what the robot is actually commanded).
    fd_v = np.diff(traj.q_rad, axis=0) / DT_S
    assert np.all(np.abs(fd_v) <= v * (1 + LIMIT_REL_TOL))
    fd_a = np.diff(traj.dq_rad_s, axis=0) / DT_S
    assert np.all(np.abs(fd_a) <= a * (1 + LIMIT_REL_TOL))
    fd_j = np.diff(traj.ddq_rad_s2, axis=0) / DT_S
    assert np.all(np.abs(fd_j) <= j * (1 + LIMIT_REL_TOL))
    # Time-optimal per segment: some joint actually uses its velocity limit (not over-slow).
    assert np.max(np.abs(traj.dq_rad_s) / v) > 0.99


@pytest.mark.parametrize("scaling", [0.05, 0.3, 1.0])
def test_scaled_limits_are_the_datasheet_times_the_scaling(scaling):
    v, a, j = scaled_limits(PANDA, scaling)
    np.testing.assert_allclose(v, scaling * DATASHEET_DQ_RAD_S, rtol=1e-12)
    np.testing.assert_allclose(a, scaling * DATASHEET_DDQ_RAD_S2, rtol=1e-12)
    np.testing.assert_allclose(j, scaling * DATASHEET_DDDQ_RAD_S3, rtol=1e-12)


def test_passes_through_every_waypoint_at_rest():
    w = random_waypoints(3)
    traj = time_parameterize(w, PANDA)
    distinct = np.vstack([w[0]] + [q for p, q in zip(w[:-1], w[1:]) if np.any(p != q)])
    assert len(traj.waypoint_times_s) == len(distinct)
    for t, q in zip(traj.waypoint_times_s, distinct):
        k = int(round(t / DT_S))
        assert traj.t_s[k] == pytest.approx(t)
        np.testing.assert_allclose(traj.q_rad[k], q, atol=ON_LINE_TOL_RAD)
        np.testing.assert_allclose(traj.dq_rad_s[k], 0.0, atol=1e-12)
        np.testing.assert_allclose(traj.sample(t), q, atol=ON_LINE_TOL_RAD)
    np.testing.assert_array_equal(traj.q_rad[-1], w[-1])
    assert traj.duration_s == pytest.approx(traj.waypoint_times_s[-1])


def test_motion_stays_on_the_straight_joint_space_edges():
    """The planner validated straight edges; the timed motion must not leave them."""
    w = random_waypoints(4)
    traj = time_parameterize(w, PANDA)
    distinct = np.vstack([w[0]] + [q for p, q in zip(w[:-1], w[1:]) if np.any(p != q)])
    for i in range(len(distinct) - 1):
        a, b = distinct[i], distinct[i + 1]
        sel = (traj.t_s >= traj.waypoint_times_s[i]) & (traj.t_s <= traj.waypoint_times_s[i + 1])
        d = b - a
        s = (traj.q_rad[sel] - a) @ d / (d @ d)
        residual = traj.q_rad[sel] - (a + s[:, None] * d)
        assert np.abs(residual).max() <= ON_LINE_TOL_RAD
        assert np.all(np.diff(s) >= -1e-12) and s.min() >= -1e-12 and s.max() <= 1 + 1e-12


def test_samples_lie_on_the_dt_grid_and_times_increase():
    traj = time_parameterize(random_waypoints(5), PANDA, dt_s=DT_S)
    np.testing.assert_allclose(traj.t_s, np.arange(len(traj.t_s)) * DT_S, atol=1e-9)
    assert traj.q_rad.shape == traj.dq_rad_s.shape == traj.ddq_rad_s2.shape == (len(traj.t_s), 7)


def test_duration_scales_with_scaling_and_is_near_the_velocity_bound():
    q0 = HOME.copy()
    q1 = HOME.copy()
    q1[0] += 1.0  # one long joint-1 move: cruise dominates
    slow = time_parameterize(np.vstack([q0, q1]), PANDA, scaling=0.05)
    fast = time_parameterize(np.vstack([q0, q1]), PANDA, scaling=0.1)
    cruise_bound_s = 1.0 / (0.05 * PANDA.dq_max_rad_s[0])
    assert cruise_bound_s < slow.duration_s < 1.05 * cruise_bound_s
    assert fast.duration_s < slow.duration_s


def test_single_waypoint_gives_a_zero_length_trajectory():
    traj = time_parameterize(HOME[None, :], PANDA)
    assert traj.duration_s == 0.0
    np.testing.assert_array_equal(traj.sample(1.0), HOME)


def test_sample_interpolates_and_clamps():
    q1 = HOME.copy()
    q1[2] += 0.2
    traj = time_parameterize(np.vstack([HOME, q1]), PANDA)
    np.testing.assert_array_equal(traj.sample(-1.0), HOME)
    np.testing.assert_array_equal(traj.sample(traj.duration_s + 5.0), q1)
    mid = traj.duration_s / 2
    assert traj.sample(np.array([mid, mid])).shape == (2, 7)
    np.testing.assert_allclose(traj.sample(mid), (HOME + q1) / 2, atol=1e-6)  # symmetric profile


def test_trajectory_is_immutable():
    traj = time_parameterize(random_waypoints(0), PANDA)
    with pytest.raises(dataclasses.FrozenInstanceError):
        traj.t_s = np.zeros(3)
    with pytest.raises(ValueError):
        traj.q_rad[0, 0] = 1.0
    assert isinstance(traj, TimedTrajectory)


@pytest.mark.parametrize("scaling", [0.0, -0.1, 1.5])
def test_bad_scaling_is_rejected(scaling):
    with pytest.raises(ValueError, match="scaling"):
        time_parameterize(random_waypoints(0), PANDA, scaling=scaling)
