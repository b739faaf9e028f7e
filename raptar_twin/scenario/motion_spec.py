"""The ``[robot]``, ``[ik]`` and ``[planning]`` sections: the robot profile and speed scaling,
the inverse-kinematics selection rule and the OMPL planner a scenario names."""

from __future__ import annotations

from dataclasses import dataclass

from raptar_twin.arm import HOME_Q_RAD
from raptar_twin.arm import PROFILES as ROBOT_PROFILES
from raptar_twin.errors import UnknownChoiceError, unknown_choice
from raptar_twin.toml_table import Table


IK_SELECTIONS = ("least_motion", "max_clearance")
# The geometric OMPL planners a scenario may name (every one the ompl 2.0.1 wheel binds; EST, SBL,
# LazyPRM*, ... are not bound). raptar_twin.motion.joint_planner maps the names to OMPL classes.
PLANNER_NAMES = (
    "RRTConnect", "RRT", "RRTstar", "InformedRRTstar", "SORRTstar", "AORRTC", "BITstar",
    "PRM", "PRMstar", "FMT", "BFMT", "KPIECE1", "BKPIECE1", "LBKPIECE1",
)


def resolve_planner_name(name: str) -> str:
    """The canonical planner name (case-insensitive match), or UnknownChoiceError (a ValueError)
    listing the choices."""
    by_lower = {n.lower(): n for n in PLANNER_NAMES}
    if name.lower() not in by_lower:
        raise UnknownChoiceError(unknown_choice("planner", name, PLANNER_NAMES))
    return by_lower[name.lower()]


@dataclass(frozen=True)
class RobotSpec:
    profile: str = "panda"
    scaling: float = 0.05  # velocity/acceleration/jerk scaling (the lab runs at 5-10 %)
    home_q_rad: tuple[float, ...] = HOME_Q_RAD
    repeatability_m: float = 1e-4  # Panda ISO 9283 pose repeatability, +-0.1 mm
    # The live safety shadow stops a hardware motion closer than this to the environment.
    # Planning keeps ik.min_clearance_m; the difference absorbs tracking error between the plan
    # and the measured arm, so a motion planned at the clearance boundary is not stopped.
    safety_clearance_m: float = 1e-3


@dataclass(frozen=True)
class IKSpec:
    selection: str = "least_motion"
    min_clearance_m: float = 0.002
    sigma_min: float = 0.01  # smallest singular value of the 6x7 Jacobian accepted
    q7_samples: int = 24  # q7 sweep resolution for the analytic enumeration


@dataclass(frozen=True)
class PlanningSpec:
    planner: str = "RRTConnect"
    timeout_s: float = 2.0


def read_robot(t: Table) -> RobotSpec:
    d = RobotSpec()
    return t.finished(RobotSpec(
        profile=t.string("profile", d.profile, choices=tuple(ROBOT_PROFILES)),
        scaling=t.number("scaling", d.scaling, gt=0.0, le=1.0),
        home_q_rad=t.numbers("home_q_rad", d.home_q_rad, length=7),
        repeatability_m=t.number("repeatability_m", d.repeatability_m, ge=0.0, le=0.01),
        safety_clearance_m=t.number("safety_clearance_m", d.safety_clearance_m, ge=0.0, le=0.1),
    ))


def read_ik(t: Table) -> IKSpec:
    d = IKSpec()
    return t.finished(IKSpec(
        selection=t.string("selection", d.selection, choices=IK_SELECTIONS),
        min_clearance_m=t.number("min_clearance_m", d.min_clearance_m, ge=0.0, le=0.1),
        sigma_min=t.number("sigma_min", d.sigma_min, ge=0.0, le=1.0),
        q7_samples=t.number("q7_samples", d.q7_samples, integer=True, ge=1, le=720),
    ))


def read_planning(t: Table) -> PlanningSpec:
    d = PlanningSpec()
    return t.finished(PlanningSpec(
        planner=t.string("planner", d.planner, choices=PLANNER_NAMES),
        timeout_s=t.number("timeout_s", d.timeout_s, gt=0.0, le=600.0),
    ))
