"""How a motion of the real Franka is shaped and timed, without franky: the planned rest
points, where a stopped arm resumes on them, the per-segment joint limits that keep franky on
the planner's straight edges, the profile's joint-limit check, and the settle and poll timing.

Pure numpy, so the offline tests check it where franky is not installed; :mod:`.franka` drives
the arm with it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from raptar_twin.arm import RobotProfile
from raptar_twin.errors import RobotFault

if TYPE_CHECKING:
    from raptar_twin.motion.trajectory import TimedTrajectory

# The first planned rest point is skipped when the arm already stands this close to it.
START_MATCH_TOL_RAD = 1e-3

# After a fault the rest of the path is only resumed if the arm stopped this close to it.
OFF_PATH_MAX_RAD = 2e-2

# Segment limits never drop below this fraction of the joint's full limit (see segment_limits).
SEGMENT_LIMIT_FLOOR = 0.005

SETTLE_SPEED_RAD_S = 1e-3  # every joint slower than this ...
SETTLE_HOLD_S = 0.1  # ... for this long counts as settled
MAX_SETTLE_S = 5.0
POLL_PERIOD_S = 0.005  # one safety-shadow check per poll (a 200 Hz shadow on 1 kHz control)


@dataclass(frozen=True)
class FrankaTiming:
    """When the arm counts as settled (every joint slower than ``settle_speed_rad_s`` for
    ``settle_hold_s``, at most ``max_settle_s``) and how often a motion is polled (one
    safety-shadow check per poll)."""

    settle_speed_rad_s: float = SETTLE_SPEED_RAD_S
    settle_hold_s: float = SETTLE_HOLD_S
    poll_period_s: float = POLL_PERIOD_S
    max_settle_s: float = MAX_SETTLE_S

    def __post_init__(self) -> None:
        for name in ("poll_period_s", "settle_speed_rad_s", "max_settle_s"):
            value = getattr(self, name)
            if not (value > 0 and math.isfinite(value)):
                raise ValueError(f"{name} must be a positive number, got {value!r}")


def planned_rest_points(trajectory: TimedTrajectory) -> np.ndarray:
    """The joint positions at which the trajectory is at rest: (N, 7), first = start."""
    return np.atleast_2d(trajectory.sample(trajectory.waypoint_times_s))


def _point_segment_distance(q: np.ndarray, a: np.ndarray, b: np.ndarray) -> tuple[float, float]:
    """(max-norm distance of q to segment a-b, path parameter s in [0, 1] of the closest point)."""
    d = b - a
    dd = float(d @ d)
    s = 0.0 if dd == 0.0 else float(np.clip((q - a) @ d / dd, 0.0, 1.0))
    return float(np.max(np.abs(q - (a + s * d)))), s


def remaining_rest_points(rest_points: np.ndarray, q_now: np.ndarray,
                          off_path_max_rad: float = OFF_PATH_MAX_RAD) -> np.ndarray:
    """The rest points still ahead of an arm that stopped at ``q_now`` on the planned polyline.

    The arm is located on the segment closest to it (ties: the earlier one) and continues with
    that segment's end (rest points it already stands at are dropped; empty when it arrived);
    raises RobotFault if it is farther than ``off_path_max_rad`` from the path.
    """
    w = np.asarray(rest_points, dtype=float)
    q = np.asarray(q_now, dtype=float)
    if len(w) == 1:
        dist, k = float(np.max(np.abs(q - w[0]))), 0
    else:
        dist, k = math.inf, 0
        for i in range(len(w) - 1):
            d_i, _ = _point_segment_distance(q, w[i], w[i + 1])
            if d_i < dist - 1e-12:
                dist, k = d_i, i
    if dist > off_path_max_rad:
        raise RobotFault(f"arm stopped {dist:.4f} rad off the planned path (more than "
                         f"{off_path_max_rad:g} rad); not resuming the motion automatically")
    ahead = w[k + 1:] if len(w) > 1 else w
    while len(ahead) and np.max(np.abs(ahead[0] - q)) <= START_MATCH_TOL_RAD:
        ahead = ahead[1:]  # already there
    return ahead


def check_joint_limits(profile: RobotProfile, trajectory: TimedTrajectory) -> None:
    """RobotFault naming the first joint whose planned position leaves the profile's range."""
    q = np.asarray(trajectory.q_rad, dtype=float)
    lo = np.asarray(profile.q_min_rad)
    hi = np.asarray(profile.q_max_rad)
    bad = ~np.isfinite(q) | (q < lo) | (q > hi)
    if bad.any():
        k, j = (int(v) for v in np.argwhere(bad)[0])
        raise RobotFault(
            f"refusing to send the trajectory: joint{j + 1} = {q[k, j]:.4f} rad at "
            f"t = {trajectory.t_s[k]:.3f} s is outside the {profile.name} range "
            f"[{lo[j]:.4f}, {hi[j]:.4f}] rad")


def segment_limits(profile: RobotProfile, caps: tuple[np.ndarray, np.ndarray, np.ndarray],
                   start, target) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Joint (velocity, acceleration, jerk) limits that keep a rest-to-rest move on the straight
    joint-space edge ``start`` -> ``target`` (franky multiplies them by the dynamics factor).

    franky time-synchronizes the joints' jerk-limited profiles, which by itself bends a
    multi-joint move off the line (measured up to 1.2e-2 rad on franky-sim). With every joint's
    limits proportional to its displacement, all joints share one time-optimal profile shape, so
    q(t) = start + s(t) (target - start), with the twin's path-parameter limits
    (``trajectory.time_parameterize``). ``caps`` (franky's maxima) scale all joints alike. A
    nearly still joint keeps at least SEGMENT_LIMIT_FLOOR of its limit, so residual commanded
    motion is absorbed quickly; its deviation from the line stays below its own tiny displacement.
    """
    d = np.abs(np.asarray(target, dtype=float) - np.asarray(start, dtype=float))
    moving = d > 0.0
    out = []
    for values, cap in zip((profile.dq_max_rad_s, profile.ddq_max_rad_s2, profile.dddq_max_rad_s3),
                           caps):
        full = np.minimum(np.asarray(values, dtype=float), np.asarray(cap, dtype=float))
        if not moving.any():
            out.append(full)
            continue
        per_unit = float(np.min(full[moving] / d[moving]))  # path-parameter limit
        limit = np.maximum(per_unit * d, SEGMENT_LIMIT_FLOOR * full)
        out.append(np.minimum(limit, full))  # rounding must never exceed franky's maximum
    return tuple(out)
