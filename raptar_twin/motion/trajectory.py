"""Time parameterization of joint-space polylines with ruckig (jerk-limited, rest-to-rest).

Approach: the cell moves quasi-statically, so the trajectory stops at every waypoint of the
(simplified, hence few-cornered) path. Each segment q(s) = q_a + s (q_b - q_a), s in [0, 1], gets
a time-optimal jerk-limited 1-DoF ruckig profile for s from rest to rest, with the path-parameter
limits v_s = min_j v_j / |dq_j| (likewise for acceleration and jerk). The motion therefore stays
exactly on the validated straight joint-space edge (a multi-DoF ruckig call would synchronize
durations but not keep the DoFs on the line), and every joint respects its own scaled limit,
with the limiting joint reaching it.

Limits: the profile's velocity, acceleration and jerk limits all multiplied by ``scaling``
(the lab's 5 % velocity/acceleration scaling; jerk is scaled too, as franky's relative dynamics
factor does). Each segment's duration is rounded up to a whole number of ``dt_s`` by slowing the
profile uniformly in time (factor k >= 1 divides v, a, j by k, k^2, k^3, so limits still hold);
that way every waypoint lies exactly on a sample.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
from ruckig import InputParameter, Result, Ruckig, Trajectory

from raptar_twin.errors import InvalidSetting, PlanningFailure

if TYPE_CHECKING:
    from raptar_twin.arm import RobotProfile

DEFAULT_SCALING = 0.05
DEFAULT_DT_S = 0.001
_DUPLICATE_TOL_RAD = 1e-12
# Ruckig's own duration is exact to ~1e-12 s; do not round a 1.000000000001-step segment up.
_GRID_ROUNDING_TOL = 1e-9


@dataclass(frozen=True, eq=False)
class TimedTrajectory:
    """Joint trajectory sampled every ``dt_s``: t_s (M,), q_rad / dq_rad_s / ddq_rad_s2 (M, 7).

    ``waypoint_times_s`` (N,) are the sample times at which the trajectory is at rest on each
    input waypoint (after dropping consecutive duplicates). All arrays are read-only.
    """

    t_s: np.ndarray
    q_rad: np.ndarray
    dq_rad_s: np.ndarray
    ddq_rad_s2: np.ndarray
    waypoint_times_s: np.ndarray
    dt_s: float

    def __post_init__(self) -> None:
        for name in ("t_s", "q_rad", "dq_rad_s", "ddq_rad_s2", "waypoint_times_s"):
            arr = np.array(getattr(self, name), dtype=float)
            arr.setflags(write=False)
            object.__setattr__(self, name, arr)

    @property
    def duration_s(self) -> float:
        return float(self.t_s[-1])

    def sample(self, t_s: float | np.ndarray) -> np.ndarray:
        """Joint positions at time(s) ``t_s`` (clamped to [0, duration]); (7,) or (K, 7).

        Linear interpolation between samples: exact on the sample grid (hence at waypoints) and
        on the straight edges (both neighbours lie on the same edge); off-grid error is at most
        a_max * dt^2 / 8 per joint (< 1e-8 rad at 5 % scaling and 1 ms).
        """
        t = np.clip(np.asarray(t_s, dtype=float), 0.0, self.duration_s)
        flat = np.atleast_1d(t)
        out = np.stack([np.interp(flat, self.t_s, self.q_rad[:, j])
                        for j in range(self.q_rad.shape[1])], axis=-1)
        return out[0] if t.ndim == 0 else out


def scaled_limits(profile: RobotProfile, scaling: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(v, a, j) per joint, each the profile limit times ``scaling``."""
    if not (0.0 < scaling <= 1.0):
        raise InvalidSetting(f"scaling must be in (0, 1], got {scaling}")
    v = scaling * np.asarray(profile.dq_max_rad_s, dtype=float)
    a = scaling * np.asarray(profile.ddq_max_rad_s2, dtype=float)
    j = scaling * np.asarray(profile.dddq_max_rad_s3, dtype=float)
    return v, a, j


def _segment_profile(v_s: float, a_s: float, j_s: float):
    """Time-optimal rest-to-rest 1-DoF profile for s: 0 -> 1; returns ruckig's Profile."""
    inp = InputParameter(1)
    inp.current_position = [0.0]
    inp.current_velocity = [0.0]
    inp.current_acceleration = [0.0]
    inp.target_position = [1.0]
    inp.target_velocity = [0.0]
    inp.target_acceleration = [0.0]
    inp.max_velocity = [v_s]
    inp.max_acceleration = [a_s]
    inp.max_jerk = [j_s]
    traj = Trajectory(1)
    result = Ruckig(1).calculate(inp, traj)
    if result not in (Result.Working, Result.Finished):
        raise PlanningFailure(f"time parameterization failed: ruckig returned {result}")
    profile = traj.profiles[0][0]
    if profile.brake.duration > 0.0 or profile.accel.duration > 0.0:
        raise PlanningFailure("time parameterization failed: unexpected ruckig pre-phase from rest")
    return traj.duration, profile


def _evaluate(profile, tau: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Evaluate a ruckig 7-phase jerk profile at times ``tau`` (vectorized): s, ds, dds."""
    durations = np.asarray(profile.t, dtype=float)
    starts = np.concatenate([[0.0], np.cumsum(durations)])
    k = np.clip(np.searchsorted(starts, tau, side="right") - 1, 0, len(durations) - 1)
    x = tau - starts[k]
    jerk = np.asarray(profile.j, dtype=float)[k]
    a0 = np.asarray(profile.a, dtype=float)[k]
    v0 = np.asarray(profile.v, dtype=float)[k]
    p0 = np.asarray(profile.p, dtype=float)[k]
    s = p0 + x * (v0 + x * (a0 / 2.0 + x * jerk / 6.0))
    ds = v0 + x * (a0 + x * jerk / 2.0)
    dds = a0 + x * jerk
    return s, ds, dds


def time_parameterize(
    waypoints_rad: np.ndarray,
    profile: RobotProfile,
    scaling: float = DEFAULT_SCALING,
    dt_s: float = DEFAULT_DT_S,
) -> TimedTrajectory:
    """Rest-to-rest jerk-limited trajectory through ``waypoints_rad`` (N, 7) on a ``dt_s`` grid."""
    w = np.asarray(waypoints_rad, dtype=float)
    if w.ndim != 2 or w.shape[0] < 1:
        raise ValueError(f"waypoints_rad must have shape (N>=1, n_joints), got {w.shape}")
    if not (dt_s > 0.0 and math.isfinite(dt_s)):
        raise InvalidSetting(f"dt_s must be positive, got {dt_s}")
    v, a, j = scaled_limits(profile, scaling)
    if v.shape != (w.shape[1],):
        raise ValueError(f"profile has {v.shape[0]} joints, waypoints have {w.shape[1]}")
    keep = [0] + [i for i in range(1, len(w))
                  if np.max(np.abs(w[i] - w[i - 1])) > _DUPLICATE_TOL_RAD]
    w = w[keep]

    t_parts, q_parts, dq_parts, ddq_parts = [], [], [], []
    waypoint_steps = [0]
    step0 = 0
    for qa, qb in zip(w[:-1], w[1:]):
        d = qb - qa
        moving = np.abs(d) > 0.0
        ratio = np.abs(d[moving])
        v_s = float(np.min(v[moving] / ratio))
        a_s = float(np.min(a[moving] / ratio))
        j_s = float(np.min(j[moving] / ratio))
        t_opt, prof = _segment_profile(v_s, a_s, j_s)
        n_steps = max(1, math.ceil(t_opt / dt_s - _GRID_ROUNDING_TOL))
        stretch = n_steps * dt_s / t_opt  # >= 1 up to the rounding tolerance
        local = np.arange(n_steps) * dt_s  # the segment end is the next segment's start
        s, ds, dds = _evaluate(prof, local / stretch)
        t_parts.append((step0 + np.arange(n_steps)) * dt_s)
        q_parts.append(qa + s[:, None] * d)
        dq_parts.append((ds / stretch)[:, None] * d)
        ddq_parts.append((dds / stretch**2)[:, None] * d)
        step0 += n_steps
        waypoint_steps.append(step0)
    # Final sample: at rest exactly on the last waypoint.
    t_parts.append(np.array([step0 * dt_s]))
    q_parts.append(w[-1][None, :])
    dq_parts.append(np.zeros((1, w.shape[1])))
    ddq_parts.append(np.zeros((1, w.shape[1])))
    return TimedTrajectory(
        t_s=np.concatenate(t_parts),
        q_rad=np.vstack(q_parts),
        dq_rad_s=np.vstack(dq_parts),
        ddq_rad_s2=np.vstack(ddq_parts),
        waypoint_times_s=np.asarray(waypoint_steps, dtype=float) * dt_s,
        dt_s=float(dt_s),
    )


def _rest_to_rest_s(v: np.ndarray, a: np.ndarray, j: np.ndarray) -> np.ndarray:
    """Time-optimal jerk-limited rest-to-rest duration for s: 0 -> 1 (closed form, vectorized);
    the profile ruckig computes in :func:`_segment_profile`, without a ruckig call per edge."""
    # Velocity limit reached: accelerate to v (with or without a constant-acceleration phase).
    t_acc = np.where(v * j >= a * a, v / a + a / j, 2.0 * np.sqrt(v / j))
    cruise = 1.0 - v * t_acc  # distance left for the constant-velocity phase
    reached = cruise >= 0.0
    # Otherwise a peak velocity below v: with the acceleration limit reached, or jerk only.
    vp = 0.5 * a * (-a / j + np.sqrt((a / j) ** 2 + 4.0 / a))
    t_a = np.where(vp * j >= a * a, 2.0 * (vp / a + a / j), 4.0 * np.cbrt(1.0 / (2.0 * j)))
    return np.where(reached, 2.0 * t_acc + np.maximum(cruise, 0.0) / v, t_a)


def straight_duration_s(q_a_rad: np.ndarray, q_b_rad: np.ndarray, profile: RobotProfile,
                        scaling: float = DEFAULT_SCALING,
                        dt_s: float = DEFAULT_DT_S) -> np.ndarray:
    """Duration of :func:`time_parameterize` on the straight edge q_a -> q_b, broadcast over
    leading axes ((..., 7) each): the edge costs of a scan-order tour, thousands per scenario."""
    d = np.abs(np.asarray(q_b_rad, float) - np.asarray(q_a_rad, float))
    v, a, j = scaled_limits(profile, scaling)
    moving = d > _DUPLICATE_TOL_RAD
    with np.errstate(divide="ignore"):
        v_s = np.min(np.where(moving, v / d, np.inf), axis=-1)
        a_s = np.min(np.where(moving, a / d, np.inf), axis=-1)
        j_s = np.min(np.where(moving, j / d, np.inf), axis=-1)
    still = ~np.any(moving, axis=-1)
    with np.errstate(invalid="ignore", divide="ignore"):
        t = _rest_to_rest_s(np.where(still, 1.0, v_s), np.where(still, 1.0, a_s),
                            np.where(still, 1.0, j_s))
    steps = np.maximum(1, np.ceil(t / dt_s - _GRID_ROUNDING_TOL))
    return np.where(still, 0.0, steps * dt_s)
