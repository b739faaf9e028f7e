"""The real Franka arm (Panda or FR3) through franky-control: the only module that imports franky.

:class:`FrankaRobot` implements :class:`~raptar_twin.backends.protocols.RobotBackend`:

* **Connect.** A TCP probe of the FCI command port (libfranka always uses 1337) bounded by
  ``connect_timeout_s``, then ``franky.Robot``; a robot that is off, unplugged or not in FCI mode
  is a one-line :class:`RobotFault` naming the host, within the timeout.
* **Dynamics.** franky's relative dynamics factor = the scenario's scaling (velocity, acceleration
  and jerk alike, as the twin's time parameterization scales them); franky's joint limits come
  from the profile, capped at franky's own maxima (franky 2.0 caps at the Panda's values, so an
  FR3 runs at most at Panda speed), and are shaped per segment (below).
* **Operator stop.** :meth:`FrankaRobot.stop` (any thread) ends the motion and is never retried.
* **Execution.** The planner's trajectory stops at rest on every waypoint
  (``TimedTrajectory.waypoint_times_s``); each straight edge between those rest points (minus a
  first one the arm already stands at) runs as one rest-to-rest ``JointWaypointMotion`` whose
  joint limits are proportional to the joints' displacements (:func:`segment_limits`), so franky's
  jerk-limited profile stays on the planner's validated straight edge (plain franky bends a
  multi-joint move off it by up to 1.2e-2 rad) with the twin's timing. Before anything is sent,
  every sample is checked against the profile's joint limits. Each motion runs asynchronously and
  is polled every ``poll_period_s`` (5 ms): each poll reads the measured and the commanded joint
  state and hands them to the optional live :class:`~raptar_twin.cell.safety.SafetyShadow`, which
  stops the arm on a clearance violation.
* **Settling.** From measured joint velocities: every joint slower than ``settle_speed_rad_s``
  for ``settle_hold_s``; the settled position must lie within :data:`SETTLED_POSITION_CHECK_RAD`
  of the last target (catches a motion that "ended" without getting there).
* **Faults and recovery policy.** A reflex / ``ControlException`` (or any franky error during a
  motion): ``recover_from_errors()``, then retry the rest of the path once from where the arm
  stopped (only if it stopped on the planned path); a second failure, or a failed recovery,
  stops the arm and raises :class:`RobotFault`, so the scan controller ends with the journal
  intact and ``run --resume`` continues. A :class:`SafetyViolation` is never retried. A lost
  connection surfaces within libfranka's 1 s UDP timeout (then recovery fails: RobotFault).

Time: durations are measured on the monotonic wall clock (the arm moves in real time); when the
run's clock is simulated (e.g. a virtual analyzer), it is advanced by the same amount so the
journal's lab timeline stays consistent.
"""

from __future__ import annotations

import math
import threading
import time
import xml.etree.ElementTree as ET
from contextlib import contextmanager
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from raptar_twin.arm import N_JOINTS, RobotProfile
from raptar_twin.backends.clock import WallClock
from raptar_twin.backends.franka_address import (  # noqa: F401 - re-exported: the arm's address
    FCI_COMMAND_PORT,
    URL_SCHEME,
    FrankaAddress,
    parse_franka_url,
)
from raptar_twin.backends.franka_motion import (
    OFF_PATH_MAX_RAD,
    START_MATCH_TOL_RAD,
    FrankaTiming,
    check_joint_limits,
    planned_rest_points,
    remaining_rest_points,
    segment_limits,
)
from raptar_twin.backends.netcheck import CONNECT_TIMEOUT_S, tcp_connect_problem
from raptar_twin.errors import RobotFault, SafetyViolation, ScenarioError

if TYPE_CHECKING:
    from raptar_twin.cell.safety import SafetyShadow
    from raptar_twin.motion.trajectory import TimedTrajectory

try:  # franky-control is a lab-day dependency; the twin never needs it
    import franky as _franky
except ImportError as _exc:  # pragma: no cover - exercised only where franky is absent
    _franky = None
    _FRANKY_IMPORT_ERROR = str(_exc)
else:
    _FRANKY_IMPORT_ERROR = ""


# Joint-space tolerance franky reaches at the end of a motion, as ``wait_settled`` declares the arm
# settled (every joint < SETTLE_SPEED_RAD_S for SETTLE_HOLD_S). Measured on franky-sim's FR3 over
# the 12-point HIL scan: median 1.3e-4, worst 1.6e-4 rad (about settle speed x franky-sim's
# position-loop lag kv/kp = 0.1 s; the arm keeps converging, 5e-5 rad a second later). 3e-4 rad
# moves the probe by at most ~0.2 mm on a 0.6 m lever (Panda pose repeatability: +-0.1 mm). The
# HIL tests hold executed positions to it.
FRANKY_JOINT_TOLERANCE_RAD = 3e-4
# A settled arm farther than this from its last target did not get there (blocked, or a motion
# that ended without reaching the goal): a fault, not a measurement.
SETTLED_POSITION_CHECK_RAD = 5e-3
# A trajectory that does not start within this of the measured state was planned from elsewhere.
START_DEVIATION_MAX_RAD = 5e-3

# A new segment starts once the commanded state is at rest (see _wait_command_at_rest).
COMMAND_REST_DQ_RAD_S = 1e-3
COMMAND_REST_DDQ_RAD_S2 = 0.1
COMMAND_REST_WAIT_S = 0.5

# Motion watchdog (wall time): franky re-times the path with its own (capped) limits, so allow
# a multiple of the planned duration plus a margin for a simulator slower than real time.
MOTION_TIMEOUT_FACTOR = 3.0
MOTION_TIMEOUT_MARGIN_S = 10.0
STOP_WAIT_S = 2.0


def _one_line(exc: BaseException) -> str:
    text = " ".join(str(exc).split())
    return text or type(exc).__name__


def _franky_errors() -> tuple[type[BaseException], ...]:
    """Every exception franky raises (its own tree, the std exceptions pybind11 maps)."""
    own = tuple(c for c in vars(_franky).values()
                if isinstance(c, type) and issubclass(c, BaseException))
    return own + (RuntimeError,)


class _MotionFailure(RobotFault):
    """A franky error while a motion ran (reflex, lost link, ...): subject to the recovery policy."""


@dataclass(frozen=True)
class FrankaExecution:
    duration_s: float  # wall time of the motion (including a recovery and retry)
    waypoints: int  # rest points sent to franky
    retried: bool
    shadow_checks: int  # safety-shadow cycles during the motion


@dataclass(frozen=True)
class RobotStatus:
    """The arm's mode and active errors, in plain names (no franky types leak out)."""

    mode: str  # libfranka RobotMode: "Idle", "Move", "Guiding", "Reflex", "UserStopped", ...
    errors: tuple[str, ...]  # active libfranka error flags, e.g. ("joint_reflex",)


@dataclass(frozen=True)
class RobotModelInfo:
    """What the robot says it is (from the URDF libfranka downloads)."""

    name: str  # "fr3", "panda", ... ("" if unknown)
    q_min_rad: tuple[float, ...] | None
    q_max_rad: tuple[float, ...] | None


def model_info_from_urdf(urdf: str) -> RobotModelInfo:
    """Robot name and revolute joint ranges, in file order (joint1..joint7)."""
    try:
        root = ET.fromstring(urdf)
    except ET.ParseError:
        return RobotModelInfo("", None, None)
    lower, upper = [], []
    for joint in root.iter("joint"):
        limit = joint.find("limit")
        if joint.get("type") == "revolute" and limit is not None:
            lower.append(float(limit.get("lower", "nan")))
            upper.append(float(limit.get("upper", "nan")))
    name = (root.get("name") or "").lower()
    if len(lower) != N_JOINTS:
        return RobotModelInfo(name, None, None)
    return RobotModelInfo(name, tuple(lower), tuple(upper))


def probe_tcp(host: str, port: int, timeout_s: float) -> None:
    """Raise RobotFault unless something accepts TCP connections on host:port within timeout."""
    problem = tcp_connect_problem(host, port, timeout_s)
    if problem is None:
        return
    timed_out, reason = problem
    if timed_out:
        raise RobotFault(f"franka {host}: no answer on the FCI port {port} within "
                         f"{timeout_s:g} s (robot off, unplugged or wrong address?)")
    raise RobotFault(f"franka {host}: cannot connect to the FCI port {port}: {reason} "
                     "(robot off, FCI not enabled in Desk, or wrong address?)")


class FrankaRobot:
    """RobotBackend for a real Franka (or franky-sim) reached at ``host`` (port 1337)."""

    def __init__(self, host: str, profile: RobotProfile, scaling: float, *,
                 clock=None, shadow: SafetyShadow | None = None,
                 connect_timeout_s: float = CONNECT_TIMEOUT_S,
                 timing: FrankaTiming | None = None) -> None:
        if _franky is None:
            raise RobotFault(f"franka {host}: franky-control is not installed "
                             f"({_FRANKY_IMPORT_ERROR}); pip install franky-control")
        if not 0.0 < scaling <= 1.0:
            raise ValueError(f"scaling must be in (0, 1], got {scaling!r}")
        if not (connect_timeout_s > 0 and math.isfinite(connect_timeout_s)):
            raise ValueError(f"connect_timeout_s must be a positive number, got "
                             f"{connect_timeout_s!r}")
        self.host = host
        self.profile = profile
        self.scaling = float(scaling)
        self.clock = clock if clock is not None else WallClock()
        timing = timing if timing is not None else FrankaTiming()
        self.settle_speed_rad_s = float(timing.settle_speed_rad_s)
        self.settle_hold_s = float(timing.settle_hold_s)
        self.shadow = shadow
        self.poll_period_s = float(timing.poll_period_s)
        self.max_settle_s = float(timing.max_settle_s)
        self._errors = _franky_errors()
        self._lock = threading.RLock()  # the virtual PXA's thread reads the state too
        self._last_target: np.ndarray | None = None
        self._stop_requested = False
        self.last_execution: FrankaExecution | None = None
        self._robot = self._connect(connect_timeout_s)
        self._configure_dynamics()

    # --- connection ------------------------------------------------------------------------
    def _connect(self, timeout_s: float):
        t0 = time.monotonic()
        probe_tcp(self.host, FCI_COMMAND_PORT, timeout_s)
        # libfranka's own TCP timeout is long; construct on a worker thread so a robot that
        # accepts the probe but never completes the handshake still fails within the timeout.
        result: dict = {}

        def connect() -> None:
            try:
                result["robot"] = _franky.Robot(self.host,
                                                realtime_config=_franky.RealtimeConfig.Ignore)
            except BaseException as exc:  # handed to the caller's thread
                result["error"] = exc

        worker = threading.Thread(target=connect, name=f"franky-connect-{self.host}", daemon=True)
        worker.start()
        worker.join(max(timeout_s - (time.monotonic() - t0), 0.0) + 0.1)
        if worker.is_alive():
            raise RobotFault(f"franka {self.host}: FCI handshake did not complete within "
                             f"{timeout_s:g} s")
        if "error" in result:
            raise RobotFault(f"franka {self.host}: cannot connect: "
                             f"{_one_line(result['error'])}") from None
        self.connect_s = time.monotonic() - t0
        return result["robot"]

    def _configure_dynamics(self) -> None:
        r = self._robot
        with self._call("set the dynamics limits"):
            self._max_dq = np.asarray(r.joint_velocity_limit.max, dtype=float)
            self._max_ddq = np.asarray(r.joint_acceleration_limit.max, dtype=float)
            self._max_dddq = np.asarray(r.joint_jerk_limit.max, dtype=float)
            r.relative_dynamics_factor = _franky.RelativeDynamicsFactor(
                self.scaling, self.scaling, self.scaling)

    @contextmanager
    def _call(self, what: str):
        """Any franky error -> RobotFault naming the host and what was being done."""
        if self._robot is None:
            raise RobotFault(f"franka {self.host}: connection is closed")
        try:
            with self._lock:
                yield
        except RobotFault:
            raise
        except self._errors as exc:
            raise RobotFault(f"franka {self.host}: {what}: {_one_line(exc)}") from exc

    # --- state -----------------------------------------------------------------------------
    def joint_positions(self) -> np.ndarray:
        with self._call("read the joint state"):
            return np.array(self._robot.current_joint_positions, dtype=float)

    def joint_velocities(self) -> np.ndarray:
        with self._call("read the joint state"):
            return np.array(self._robot.current_joint_velocities, dtype=float)

    @property
    def franky_robot(self):
        """The underlying ``franky.Robot`` (diagnostics; bypasses the safety shadow)."""
        return self._robot

    def robot_state(self):
        """franky's full RobotState (mode, errors, ...), for preflight and diagnostics."""
        with self._call("read the robot state"):
            return self._robot.state

    def status(self) -> RobotStatus:
        state = self.robot_state()
        errors = state.current_errors
        flags = tuple(name for name in dir(type(errors))
                      if isinstance(getattr(type(errors), name), property)
                      and getattr(errors, name) is True)
        return RobotStatus(str(state.robot_mode).split(".")[-1], flags)

    def model_info(self) -> RobotModelInfo:
        with self._call("read the robot model"):
            urdf = self._robot.model_urdf
        return model_info_from_urdf(urdf)

    def dynamics_limits(self) -> dict[str, tuple[float, ...]]:
        """franky's effective joint limits (rad/s, rad/s^2, rad/s^3) before the scaling factor."""
        r = self._robot
        with self._call("read the dynamics limits"):
            return {"dq_max_rad_s": tuple(map(float, r.joint_velocity_limit.get())),
                    "ddq_max_rad_s2": tuple(map(float, r.joint_acceleration_limit.get())),
                    "dddq_max_rad_s3": tuple(map(float, r.joint_jerk_limit.get()))}

    # --- motion ----------------------------------------------------------------------------
    def check_limits(self, trajectory: TimedTrajectory) -> None:
        check_joint_limits(self.profile, trajectory)

    def execute(self, trajectory: TimedTrajectory) -> FrankaExecution:
        self.check_limits(trajectory)
        q_now = self.joint_positions()
        start_dev = float(np.max(np.abs(np.asarray(trajectory.q_rad[0]) - q_now)))
        if start_dev > START_DEVIATION_MAX_RAD:
            raise RobotFault(f"trajectory does not start at the measured joint state "
                             f"(max deviation {start_dev:.4f} rad)")
        rest = planned_rest_points(trajectory)
        self._last_target = rest[-1].copy()
        self._stop_requested = False
        timeout_s = MOTION_TIMEOUT_FACTOR * trajectory.duration_s + MOTION_TIMEOUT_MARGIN_S
        t0 = time.monotonic()
        checks0 = self._shadow_cycles()
        retried = False
        try:
            sent = self._follow(rest, q_now, timeout_s)
        except _MotionFailure as first:
            if self._stop_requested:  # an operator's stop is final, never retried
                raise RobotFault(f"franka {self.host}: motion stopped on request") from first
            retried = True
            sent = self._recover_and_retry(rest, first, timeout_s)
        elapsed = time.monotonic() - t0
        self._account(elapsed)
        self.last_execution = FrankaExecution(elapsed, sent, retried,
                                              self._shadow_cycles() - checks0)
        return self.last_execution

    def _recover_and_retry(self, rest: np.ndarray, first: RobotFault, timeout_s: float) -> int:
        try:
            self.recover()
            q_now = self.joint_positions()
            remaining = remaining_rest_points(rest, q_now)
        except RobotFault as exc:
            self._stop_quietly()
            raise RobotFault(f"{first}; recovery failed: {exc}") from exc
        try:
            return self._follow(np.vstack([q_now, remaining]), q_now, timeout_s)
        except _MotionFailure as second:
            self._stop_quietly()
            raise RobotFault(f"{first}; recovered, retry failed too: {second}; arm stopped") \
                from second

    def _follow(self, rest: np.ndarray, q_now: np.ndarray, timeout_s: float) -> int:
        """Move through ``rest`` (minus a start the arm is at), one straight segment per motion."""
        targets = [np.asarray(t, dtype=float) for t in rest]
        start = targets[0]
        if np.max(np.abs(start - q_now)) <= START_MATCH_TOL_RAD:
            targets = targets[1:]
        else:
            start = q_now
        deadline = time.monotonic() + timeout_s
        sent = 0
        for target in targets:
            if np.max(np.abs(target - start)) > 0.0:
                self._move_segment(start, target, deadline, timeout_s)
                sent += 1
            start = target
        return sent

    def _move_segment(self, start: np.ndarray, target: np.ndarray, deadline: float,
                      timeout_s: float) -> None:
        f, r = _franky, self._robot
        # franky starts from the commanded state: shape the limits for the edge it will really
        # drive (it differs from ``start`` by at most the start-match tolerance, or the tracking
        # lag after an abort).
        q_cmd = self._wait_command_at_rest()
        if np.max(np.abs(q_cmd - start)) > OFF_PATH_MAX_RAD:
            q_cmd = start  # a stale or odd command: fall back to the planned edge's shape
        v, a, j = segment_limits(self.profile, (self._max_dq, self._max_ddq, self._max_dddq),
                                 q_cmd, target)
        with self._call("set the segment limits"):
            r.joint_velocity_limit.set(v)
            r.joint_acceleration_limit.set(a)
            r.joint_jerk_limit.set(j)
            r.move(f.JointWaypointMotion([f.JointWaypoint(f.JointState(target))]),
                   asynchronous=True)
        while True:
            try:
                with self._lock:
                    finished = r.join_motion(self.poll_period_s)
            except self._errors as exc:
                raise _MotionFailure(f"franka {self.host}: motion aborted: {_one_line(exc)}") \
                    from exc
            self._check_shadow()
            if finished:
                return
            if time.monotonic() > deadline:
                self._stop_quietly()
                raise RobotFault(f"franka {self.host}: motion did not finish within "
                                 f"{timeout_s:.1f} s; arm stopped")

    def _wait_command_at_rest(self) -> np.ndarray:
        """franky starts a motion from the commanded state (q_d, dq_d, ddq_d). The real arm's is
        exactly at rest after a motion; franky-sim's derivatives are smoothed finite differences
        that decay over ~0.3 s, and starting on them bends the next segment (up to 0.07 rad seen).
        Wait (bounded) until the commanded state is at rest, past the bound go anyway; returns
        the commanded joint positions q_d."""
        deadline = time.monotonic() + COMMAND_REST_WAIT_S
        while True:
            with self._call("read the robot state"):
                st = self._robot.state
                q_d, dq_d, ddq_d = (np.array(x, dtype=float) for x in (st.q_d, st.dq_d, st.ddq_d))
            if ((np.max(np.abs(dq_d)) < COMMAND_REST_DQ_RAD_S
                 and np.max(np.abs(ddq_d)) < COMMAND_REST_DDQ_RAD_S2)
                    or time.monotonic() > deadline):
                return q_d
            time.sleep(self.poll_period_s)

    def _shadow_cycles(self) -> int:
        return 0 if self.shadow is None else self.shadow.cycles

    def _check_shadow(self) -> None:
        if self.shadow is None:
            return
        with self._call("read the joint state"):
            state = self._robot.state
            q, q_d = np.array(state.q, dtype=float), np.array(state.q_d, dtype=float)
        try:
            self.shadow.check(q, q_d)
        except SafetyViolation:
            self._stop_quietly()
            raise

    def _stop_quietly(self) -> None:
        """Stop whatever runs and wait for the motion thread to end; errors here are moot."""
        if self._robot is None:
            return
        try:
            with self._lock:
                self._robot.stop()
        except self._errors:
            pass
        deadline = time.monotonic() + STOP_WAIT_S
        while time.monotonic() < deadline:
            try:
                with self._lock:
                    if self._robot.join_motion(self.poll_period_s):
                        return
            except self._errors:
                return  # the preempted motion reports its abort: it has ended

    def wait_settled(self) -> float:
        """Block until every joint is slower than settle_speed_rad_s for settle_hold_s; returns
        the settling time (s). RobotFault on timeout or if the arm settled off its target."""
        t0 = time.monotonic()
        quiet_since = None
        while True:
            dq = self.joint_velocities()
            self._check_shadow()
            now = time.monotonic()
            if float(np.max(np.abs(dq))) < self.settle_speed_rad_s:
                quiet_since = now if quiet_since is None else quiet_since
                if now - quiet_since >= self.settle_hold_s:
                    break
            else:
                quiet_since = None
            if now - t0 > self.max_settle_s:
                raise RobotFault(f"franka {self.host}: arm did not settle within "
                                 f"{self.max_settle_s:g} s (max joint speed "
                                 f"{np.max(np.abs(dq)):.2e} rad/s)")
            time.sleep(self.poll_period_s)
        if self._last_target is not None:
            err = np.abs(self.joint_positions() - self._last_target)
            j = int(np.argmax(err))
            if err[j] > SETTLED_POSITION_CHECK_RAD:
                raise RobotFault(f"franka {self.host}: arm settled {err[j]:.4f} rad from its "
                                 f"target on joint{j + 1} (blocked, or the motion ended early)")
        elapsed = time.monotonic() - t0
        self._account(elapsed)
        return elapsed

    def _account(self, elapsed_s: float) -> None:
        """Real time already passed on a wall clock; a simulated clock is advanced by it."""
        if not isinstance(self.clock, WallClock):
            self.clock.sleep(elapsed_s)

    def stop(self) -> None:
        """Stop any motion (from any thread); a motion stopped this way is not retried."""
        self._stop_requested = True
        with self._call("stop"):
            self._robot.stop()

    def recover(self) -> None:
        with self._call("automatic error recovery"):
            ok = self._robot.recover_from_errors()
        if not ok:
            raise RobotFault(f"franka {self.host}: automatic error recovery did not succeed "
                             "(check the robot's state in Desk)")

    def close(self) -> None:
        robot, self._robot = self._robot, None
        if robot is not None:
            try:
                if robot.is_in_control:
                    robot.stop()
            except self._errors:
                pass
            del robot  # franky disconnects when the Robot is destroyed

    def __enter__(self) -> FrankaRobot:
        return self

    def __exit__(self, *exc) -> None:
        self.close()
