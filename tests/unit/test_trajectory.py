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


# --- Added to pin down behaviours that mutation testing showed unchecked -------------------------
# Every oracle below is independent of the code under test: finite differences / quadrature of
# the samples themselves, or closed-form values computed here by hand.

def _multi_joint_segment() -> np.ndarray:
    """One long multi-joint segment (cruise and acceleration plateaus are reached)."""
    q1 = HOME + np.array([0.6, -0.3, 0.45, 0.2, -0.5, 0.35, 0.8])
    return np.vstack([HOME, q1])


def _rest_to_rest_time_s(distance: float, v: float, a: float, j: float) -> float:
    """Closed-form time-optimal jerk-limited rest-to-rest time when v and a are both reached."""
    assert distance >= v * v / a + v * a / j  # the velocity plateau is reached
    return distance / v + v / a + a / j


@pytest.mark.parametrize("dt_s", [0.0, -1e-3, float("inf"), float("nan")])
def test_non_positive_or_non_finite_dt_is_rejected(dt_s):
    with pytest.raises(ValueError, match="dt_s"):
        time_parameterize(_multi_joint_segment(), PANDA, dt_s=dt_s)


@pytest.mark.parametrize("bad", [np.zeros((0, 7)), HOME, np.zeros((2, 3, 7))],
                         ids=["no-waypoint", "1-d", "3-d"])
def test_malformed_waypoint_arrays_are_rejected(bad):
    with pytest.raises(ValueError, match="waypoints_rad"):
        time_parameterize(bad, PANDA)


def test_joint_count_mismatch_is_rejected_naming_both_counts():
    with pytest.raises(ValueError, match="profile has 7 joints, waypoints have 6"):
        time_parameterize(np.zeros((2, 6)), PANDA)


def test_trajectory_records_its_sample_period():
    traj = time_parameterize(_multi_joint_segment(), PANDA, dt_s=0.004)
    assert traj.dt_s == 0.004
    assert isinstance(traj.dt_s, float)


@pytest.mark.parametrize("scaling", [0.05, 1.0])
def test_sampled_acceleration_is_the_derivative_of_the_sampled_velocity(scaling):
    """Where the acceleration is on a plateau, dq is linear in t, so the central difference of the
    sampled velocity is exact (up to round-off) and must equal the sampled acceleration. This holds
    for the time-stretched segment too: v / k and a / k^2 for stretch factor k."""
    dt = 0.001
    traj = time_parameterize(_multi_joint_segment(), PANDA, scaling=scaling, dt_s=dt)
    dq, ddq = traj.dq_rad_s, traj.ddq_rad_s2
    fd = (dq[2:] - dq[:-2]) / (2 * dt)
    mid = ddq[1:-1]
    # Plateau samples (selection only): the acceleration equals both neighbours and is non-zero.
    plateau = (np.all(np.abs(ddq[:-2] - mid) <= 1e-12 * np.abs(mid), axis=1)
               & np.all(np.abs(ddq[2:] - mid) <= 1e-12 * np.abs(mid), axis=1)
               & np.all(np.abs(mid) > 0.0, axis=1))
    assert plateau.sum() > 50
    np.testing.assert_allclose(fd[plateau], mid[plateau], rtol=1e-8, atol=0.0)


@pytest.mark.parametrize("scaling", [0.05, 1.0])
def test_sampled_velocity_is_the_derivative_of_the_sampled_position(scaling):
    """In a constant-acceleration stretch q is quadratic: the central difference is exact."""
    dt = 0.001
    traj = time_parameterize(_multi_joint_segment(), PANDA, scaling=scaling, dt_s=dt)
    q, dq, ddq = traj.q_rad, traj.dq_rad_s, traj.ddq_rad_s2
    fd = (q[2:] - q[:-2]) / (2 * dt)
    mid = ddq[1:-1]
    flat = (np.all(np.abs(ddq[:-2] - mid) <= 1e-12 * np.abs(mid) + 1e-300, axis=1)
            & np.all(np.abs(ddq[2:] - mid) <= 1e-12 * np.abs(mid) + 1e-300, axis=1))
    assert flat.sum() > 100
    np.testing.assert_allclose(fd[flat], dq[1:-1][flat], rtol=0.0, atol=1e-9)


def test_position_is_the_integral_of_the_sampled_velocity():
    """Cumulative Hermite quadrature of (dq, ddq) -- exact for the cubic position inside each jerk
    phase -- reproduces the sampled positions, jerk phases included (a wrong cubic term shows up
    there only)."""
    dt = 1e-4
    traj = time_parameterize(_multi_joint_segment(), PANDA, scaling=0.05, dt_s=dt)
    q, dq, ddq = traj.q_rad, traj.dq_rad_s, traj.ddq_rad_s2
    increments = dt / 2 * (dq[1:] + dq[:-1]) - dt * dt / 12 * (ddq[1:] - ddq[:-1])
    integrated = q[0] + np.vstack([np.zeros((1, q.shape[1])), np.cumsum(increments, axis=0)])
    np.testing.assert_allclose(integrated, q, rtol=0.0, atol=3e-9)


def test_step_count_lands_the_last_sample_exactly_on_the_optimal_duration():
    """A single-joint move whose closed-form optimal duration is an exact multiple of dt takes
    exactly that many steps (no spurious extra step from round-off)."""
    v, a, j = 0.05 * DATASHEET_DQ_RAD_S[0], 0.05 * DATASHEET_DDQ_RAD_S2[0], 0.05 * DATASHEET_DDDQ_RAD_S3[0]
    distance = 0.2
    t_opt = _rest_to_rest_time_s(distance, v, a, j)
    n = 100
    dt = t_opt / n
    q1 = HOME.copy()
    q1[0] += distance
    traj = time_parameterize(np.vstack([HOME, q1]), PANDA, scaling=0.05, dt_s=dt)
    assert len(traj.t_s) == n + 1
    assert traj.duration_s == pytest.approx(t_opt, rel=1e-12)
    np.testing.assert_allclose(traj.waypoint_times_s, [0.0, t_opt], rtol=1e-12)
    np.testing.assert_array_equal(traj.q_rad[-1], q1)


def test_a_segment_shorter_than_one_step_takes_exactly_one_step():
    # 1e-6 rad on joint 1: even the pure-jerk profile takes (32 d / j)^(1/3) ~ 4.4 ms << 0.1 s.
    q1 = HOME.copy()
    q1[0] += 1e-6
    assert (32 * 1e-6 / (0.05 * DATASHEET_DDDQ_RAD_S3[0])) ** (1 / 3) < 0.01
    traj = time_parameterize(np.vstack([HOME, q1]), PANDA, dt_s=0.1)
    np.testing.assert_allclose(traj.t_s, [0.0, 0.1], rtol=0, atol=1e-15)
    np.testing.assert_array_equal(traj.q_rad, np.vstack([HOME, q1]))


def test_waypoints_within_the_duplicate_tolerance_are_merged():
    base = HOME.copy()
    base[0] = 0.0  # so that a 1e-12 step is represented exactly
    at_tol = base.copy()
    at_tol[0] = 1e-12
    assert np.max(np.abs(at_tol - base)) == 1e-12
    traj = time_parameterize(np.vstack([base, at_tol]), PANDA)
    assert len(traj.waypoint_times_s) == 1 and traj.duration_s == 0.0
    above = base.copy()
    above[0] = 1e-11
    traj = time_parameterize(np.vstack([base, above]), PANDA)
    assert len(traj.waypoint_times_s) == 2 and traj.duration_s > 0.0


def test_joints_that_do_not_move_stay_exactly_constant_without_numerical_warnings():
    import warnings

    q1 = HOME.copy()
    q1[[1, 4]] += [0.3, -0.2]  # joints 2 and 5 move, the others stay
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # no divide-by-zero on the still joints
        traj = time_parameterize(np.vstack([HOME, q1]), PANDA)
    still = [0, 2, 3, 5, 6]
    np.testing.assert_array_equal(traj.q_rad[:, still], np.broadcast_to(HOME[still], (len(traj.t_s), 5)))
    np.testing.assert_array_equal(traj.dq_rad_s[:, still], 0.0)
    np.testing.assert_array_equal(traj.ddq_rad_s2[:, still], 0.0)
    # The limiting moving joint reaches its scaled velocity limit (less the grid stretch, a few
    # 1e-4 here): the still joints' zero displacement did not enter the path-parameter limits.
    v = 0.05 * DATASHEET_DQ_RAD_S
    peak = np.max(np.abs(traj.dq_rad_s[:, [1, 4]]) / v[[1, 4]])
    assert 0.999 < peak <= 1 + LIMIT_REL_TOL


def test_segment_profile_evaluates_to_rest_at_and_beyond_its_end():
    """_evaluate on the phase boundaries, the profile end and round-off around 0 and the end."""
    from raptar_twin.motion.trajectory import _evaluate, _segment_profile

    v, a, j = 0.5, 2.0, 400.0
    t_opt, prof = _segment_profile(v, a, j)
    assert t_opt == pytest.approx(_rest_to_rest_time_s(1.0, v, a, j), rel=1e-12)
    tau = np.array([-1e-15, 0.0, t_opt, t_opt * (1 + 1e-15), t_opt + 1e-12])
    s, ds, dds = _evaluate(prof, tau)
    np.testing.assert_allclose(s, [0.0, 0.0, 1.0, 1.0, 1.0], atol=1e-9)
    np.testing.assert_allclose(ds, 0.0, atol=1e-9)
    np.testing.assert_allclose(dds, 0.0, atol=1e-6)
    # Hand-computed mid-cruise state: after the acceleration phase (v/a + a/j) s rises at v.
    t_acc = v / a + a / j
    t_mid = t_opt / 2
    s_mid, ds_mid, dds_mid = _evaluate(prof, np.array([t_mid]))
    assert ds_mid[0] == pytest.approx(v, rel=1e-12) and dds_mid[0] == pytest.approx(0.0, abs=1e-9)
    assert s_mid[0] == pytest.approx(0.5, abs=1e-12)  # symmetric profile
    assert t_acc < t_mid


def test_sample_clamps_times_outside_the_trajectory_to_the_end_points():
    w = _multi_joint_segment()
    traj = time_parameterize(w, PANDA)
    out = traj.sample(np.array([-1e3, -1e-9, 0.0, traj.duration_s, traj.duration_s + 1e-9, 1e3]))
    np.testing.assert_array_equal(out[:3], np.broadcast_to(w[0], (3, 7)))
    np.testing.assert_array_equal(out[3:], np.broadcast_to(w[1], (3, 7)))
    assert traj.sample(np.inf).shape == (7,)
    np.testing.assert_array_equal(traj.sample(np.inf), w[1])
    np.testing.assert_array_equal(traj.sample(-np.inf), w[0])
