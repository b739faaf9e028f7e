"""Lab-day preflight: everything that can be checked before the first real motion.

``run_preflight(scenario, robot_url, analyzer_resource, timeout_s=...)`` connects to the robot and
the analyzer (each within ``timeout_s``; a failure to connect *raises* RobotFault /
InstrumentError with a one-line message, which the CLI maps to exit 3), then runs the checks and
returns a frozen :class:`PreflightReport`:

=================  ==========================================================================
robot link         connected to franka://HOST (time taken)
analyzer link      VISA resource opened
analyzer identity  ``*IDN?`` is a supported Keysight X-series (N9030A/B, N9040B)
analyzer settings  configure the scenario's settings, read them back, every field equal
robot model        the arm's URDF names the scenario's profile (fr3 / panda) and the profile's
                   joint box lies inside the arm's joint ranges
robot state        no active errors, idle, at rest, measured q inside the profile's limits and
                   clear of the nominal cell (the live safety shadow would stop at once otherwise)
home reachable     a collision-free plan from the measured state to home in the nominal scene
scan plan          the whole scan planned in the twin: coverage (>= the scenario's
                   expect.coverage_min, else every point) and the estimated lab time
=================  ==========================================================================

``robot_url`` / ``analyzer_resource`` may be ``"twin"``: that side is then not checked (e.g.
``--robot twin --analyzer VISA`` checks the instrument chain with no robot).
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass, fields

import numpy as np

from raptar_twin.arm import RobotProfile, get_profile
from raptar_twin.backends.campaign_backends import TWIN, connect_analyzer, connect_franka
from raptar_twin.errors import InvalidArgument, PlanningFailure, RaptarError, RobotFault
from raptar_twin.scenario.spec import Scenario

CATEGORIES = ("robot", "analyzer", "plan")
SETTINGS_REL_TOL = 1e-6  # read-back equality for numeric analyzer settings


@dataclass(frozen=True)
class PreflightCheck:
    name: str
    category: str  # "robot" | "analyzer" | "plan"
    ok: bool
    detail: str


@dataclass(frozen=True)
class PreflightReport:
    scenario: str
    robot: str
    analyzer: str
    checks: tuple[PreflightCheck, ...]
    plan: dict | None = None  # the dry-run plan (campaign.dry_run.plan)
    wall_s: float = 0.0

    @property
    def ok(self) -> bool:
        return all(c.ok for c in self.checks)

    @property
    def failed(self) -> tuple[PreflightCheck, ...]:
        return tuple(c for c in self.checks if not c.ok)

    def lines(self) -> list[str]:
        width = max((len(c.name) for c in self.checks), default=0)
        out = [f"preflight {self.scenario}: robot {self.robot}, analyzer {self.analyzer}"]
        out += [f"  [{'ok' if c.ok else 'FAIL':>4}] {c.name:<{width}}  {c.detail}"
                for c in self.checks]
        out.append(f"preflight {'passed' if self.ok else 'FAILED'} "
                   f"({len(self.checks) - len(self.failed)}/{len(self.checks)} checks ok)")
        return out

    def to_json_dict(self) -> dict:
        plan = None if self.plan is None else {k: v for k, v in self.plan.items()
                                                 if k != "unreachable"}
        return {"scenario": self.scenario, "robot": self.robot, "analyzer": self.analyzer,
                "ok": self.ok, "checks": [asdict(c) for c in self.checks], "plan": plan,
                "wall_s": self.wall_s}


# --- connections -----------------------------------------------------------------------------

# --- checks ----------------------------------------------------------------------------------

def _check(name: str, category: str, fn: Callable[[], str]) -> PreflightCheck:
    """Run one check: its detail on success; a RaptarError (or a failed assertion) fails it."""
    try:
        return PreflightCheck(name, category, True, fn())
    except (RaptarError, _Fail) as exc:
        return PreflightCheck(name, category, False, " ".join(str(exc).split()))


class _Fail(Exception):
    pass


def _settings_diff(wanted, got) -> list[str]:
    diffs = []
    for f in fields(wanted):
        a, b = getattr(wanted, f.name), getattr(got, f.name)
        if isinstance(a, float):
            same = math.isclose(a, float(b), rel_tol=SETTINGS_REL_TOL, abs_tol=1e-12)
        else:
            same = a == b
        if not same:
            diffs.append(f"{f.name} set {a!r}, reads {b!r}")
    return diffs


def _analyzer_checks(scenario: Scenario, analyzer) -> list[PreflightCheck]:
    from raptar_twin.campaign.controller import analyzer_settings

    checks = [_check("analyzer identity", "analyzer", analyzer.identify)]

    def settings() -> str:
        wanted = analyzer_settings(scenario)
        analyzer.configure(wanted)
        diffs = _settings_diff(wanted, analyzer.read_settings())
        if diffs:
            raise _Fail("read-back differs: " + "; ".join(diffs))
        return (f"read back: fc {wanted.center_hz / 1e9:g} GHz, span {wanted.span_hz / 1e6:g} MHz, "
                f"RBW {wanted.rbw_hz / 1e3:g} kHz, VBW {wanted.vbw_hz / 1e3:g} kHz, "
                f"{wanted.detector}/{wanted.trace_type}, {wanted.sweep_points} points, "
                f"input {wanted.input_port}")

    checks.append(_check("analyzer settings", "analyzer", settings))
    return checks


def _model_check(robot, profile: RobotProfile) -> str:
    info = robot.model_info()
    if info.name and profile.name not in info.name:
        raise _Fail(f"the arm is a {info.name!r}, the scenario's [robot] profile is "
                    f"{profile.name!r}")
    if info.q_min_rad is None:
        return f"{info.name or 'unnamed'} arm (no joint ranges in its model)"
    for j in range(profile.dof):
        lo, hi = profile.q_min_rad[j], profile.q_max_rad[j]
        if lo < info.q_min_rad[j] or hi > info.q_max_rad[j]:
            raise _Fail(f"joint{j + 1}: profile range [{lo:.4f}, {hi:.4f}] rad exceeds the arm's "
                        f"[{info.q_min_rad[j]:.4f}, {info.q_max_rad[j]:.4f}] rad")
    return f"{info.name} arm; the {profile.name} joint box lies inside its joint ranges"


def _state_check(robot, profile: RobotProfile, q: np.ndarray, shadow) -> str:
    status = robot.status()
    if status.errors:
        raise _Fail(f"robot reports errors: {', '.join(status.errors)} (recover in Desk or "
                    "with automatic error recovery)")
    mode = status.mode
    if mode.lower() != "idle":
        raise _Fail(f"robot mode is {mode}, expected Idle (unlock the brakes, activate FCI, "
                    "release the stop)")
    speed = float(np.max(np.abs(robot.joint_velocities())))
    if speed > robot.settle_speed_rad_s:
        raise _Fail(f"arm is moving ({speed:.2e} rad/s)")
    bad = profile.violated_joints(q)
    if bad:
        j = bad[0]
        raise _Fail(f"joint{j + 1} = {q[j]:.4f} rad is outside the {profile.name} range "
                    f"[{profile.q_min_rad[j]:.4f}, {profile.q_max_rad[j]:.4f}] rad")
    report = shadow.checker.check(q)
    if not report.free:
        raise _Fail(f"measured state is not clear of the nominal cell: {report.describe()} "
                    f"(min clearance {shadow.min_clearance_m * 1000:.1f} mm)")
    return (f"{mode}, no errors, at rest, q = [{', '.join(f'{v:.3f}' for v in q)}] rad inside "
            f"the {profile.name} limits and clear of the cell")


def _home_check(planner, q: np.ndarray) -> str:
    try:
        plan, traj = planner.plan_to(q, planner.home_q)
    except PlanningFailure as exc:
        raise _Fail(f"no collision-free path home: {exc}") from None
    return (f"{len(plan.waypoints_rad)} waypoint(s), {plan.path_length_rad:.2f} rad joint travel, "
            f"{traj.duration_s:.1f} s at {planner.scenario.robot.scaling:g} scaling")


def _plan_check(scenario: Scenario, summary: dict) -> str:
    need = scenario.expect.coverage_min
    need = 1.0 if need is None else need
    text = (f"{summary['reachable']}/{summary['points']} points reachable "
            f"(coverage {summary['coverage'] * 100:.1f} %, need {need * 100:.1f} %), "
            f"estimated lab time {summary['estimated_lab_s'] / 60:.1f} min, "
            f"{summary['home_fallbacks']} home fallback(s)")
    if summary["coverage"] < need - 1e-12:
        first = summary["unreachable"][0] if summary["unreachable"] else None
        example = "" if first is None else (f"; e.g. point {first['index']} (phi "
                                            f"{first['phi_deg']:g}, theta {first['theta_deg']:g}): "
                                            f"{first['reason']}")
        raise _Fail(text + example)
    return text


def run_preflight(scenario: Scenario, robot_url: str, analyzer_resource: str, *,
                  timeout_s: float,
                  progress: Callable[[int, int], None] | None = None) -> PreflightReport:
    """Connect, check, plan; see the module docstring. Raises RobotFault / InstrumentError
    (one line, within ``timeout_s`` each) when the robot or the analyzer cannot be reached;
    ScenarioError for a malformed ``franka://`` URL."""
    from raptar_twin.campaign.dry_run import plan as plan_scan
    from raptar_twin.cell.safety import SafetyShadow
    from raptar_twin.motion.point_motion import MotionPlanner

    if not (timeout_s > 0 and math.isfinite(timeout_s)):
        raise InvalidArgument(f"timeout_s must be a positive number, got {timeout_s!r}")
    t_wall = time.perf_counter()
    profile = get_profile(scenario.robot.profile)
    checks: list[PreflightCheck] = []
    robot = analyzer = None
    try:
        if robot_url != TWIN:
            robot = connect_franka(robot_url, scenario, shadow=False, timeout_s=timeout_s)
            checks.append(PreflightCheck("robot link", "robot", True,
                                         f"franka://{robot.host} connected in "
                                         f"{robot.connect_s * 1e3:.0f} ms"))
        if analyzer_resource != TWIN:
            t0 = time.perf_counter()
            analyzer = connect_analyzer(analyzer_resource, timeout_s)
            checks.append(PreflightCheck("analyzer link", "analyzer", True,
                                         f"{analyzer_resource} opened in "
                                         f"{(time.perf_counter() - t0) * 1e3:.0f} ms"))
            checks += _analyzer_checks(scenario, analyzer)
        planner = MotionPlanner(scenario, profile=profile)
        if robot is not None:
            shadow = SafetyShadow(planner.scene, scenario.robot.safety_clearance_m)
            checks.append(_check("robot model", "robot", lambda: _model_check(robot, profile)))
            try:
                q = robot.joint_positions()
            except RobotFault as exc:
                checks.append(PreflightCheck("robot state", "robot", False, str(exc)))
            else:
                checks.append(_check("robot state", "robot",
                                     lambda: _state_check(robot, profile, q, shadow)))
                checks.append(_check("home reachable", "plan", lambda: _home_check(planner, q)))
        summary = plan_scan(scenario, motion_planner=planner, progress=progress)
        checks.append(_check("scan plan", "plan", lambda: _plan_check(scenario, summary)))
    finally:
        if analyzer is not None:
            analyzer.close()
        if robot is not None:
            robot.close()
    return PreflightReport(scenario.name, robot_url, analyzer_resource, tuple(checks), summary,
                           time.perf_counter() - t_wall)
