"""Joint-space limits of the Franka arms the cell can carry, and where the project's Panda MJCF lives.

Numbers are Franka's published datasheet values ("Robot and interface specifications", Limits
for Panda / Limits for Franka Research 3). The FR3 position box is the datasheet's full range;
frankik ships a smaller, conservative FR3 box (`frankik.q_min_fr3` / `q_max_fr3`) that lies inside
it, so IK results from frankik always pass `FR3.contains`.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from importlib.resources import files
from pathlib import Path

from raptar_twin.errors import UnknownChoiceError, unknown_choice

N_JOINTS = 7


@dataclass(frozen=True)
class RobotProfile:
    """Per-joint limits of one arm model (index 0 = joint1)."""

    name: str
    q_min_rad: tuple[float, ...]
    q_max_rad: tuple[float, ...]
    dq_max_rad_s: tuple[float, ...]
    ddq_max_rad_s2: tuple[float, ...]
    dddq_max_rad_s3: tuple[float, ...]
    tau_max_nm: tuple[float, ...]

    def __post_init__(self) -> None:
        for field_name in ("q_min_rad", "q_max_rad", "dq_max_rad_s", "ddq_max_rad_s2",
                           "dddq_max_rad_s3", "tau_max_nm"):
            values = getattr(self, field_name)
            if len(values) != N_JOINTS:
                raise ValueError(f"{self.name}: {field_name} has {len(values)} values, expected {N_JOINTS}")
            if field_name not in ("q_min_rad", "q_max_rad") and not all(v > 0 for v in values):
                raise ValueError(f"{self.name}: {field_name} must be positive, got {values}")
        for i, (lo, hi) in enumerate(zip(self.q_min_rad, self.q_max_rad)):
            if not lo < hi:
                raise ValueError(f"{self.name}: joint{i + 1} q_min_rad {lo} is not below q_max_rad {hi}")

    @property
    def dof(self) -> int:
        return N_JOINTS

    def violated_joints(self, q_rad: Sequence[float], margin_rad: float = 0.0) -> tuple[int, ...]:
        """0-based indices of the joints outside [q_min + margin, q_max - margin] (NaN counts as outside).

        The joint's name in the MJCF is ``f"joint{index + 1}"``.
        """
        if len(q_rad) != N_JOINTS:
            raise ValueError(f"expected {N_JOINTS} joint values, got {len(q_rad)}")
        if not margin_rad >= 0.0:
            raise ValueError(f"margin_rad must be >= 0, got {margin_rad}")
        bad = []
        for i, (q, lo, hi) in enumerate(zip(q_rad, self.q_min_rad, self.q_max_rad)):
            q = float(q)
            if math.isnan(q) or not (lo + margin_rad <= q <= hi - margin_rad):
                bad.append(i)
        return tuple(bad)

    def contains(self, q_rad: Sequence[float], margin_rad: float = 0.0) -> bool:
        """True when every joint is inside its position range shrunk by ``margin_rad`` on both sides."""
        return not self.violated_joints(q_rad, margin_rad)


# Panda (FER): Franka "Limits for Panda"; the same numbers are libfranka's kMaxJoint* constants.
PANDA = RobotProfile(
    name="panda",
    q_min_rad=(-2.8973, -1.7628, -2.8973, -3.0718, -2.8973, -0.0175, -2.8973),
    q_max_rad=(2.8973, 1.7628, 2.8973, -0.0698, 2.8973, 3.7525, 2.8973),
    dq_max_rad_s=(2.1750, 2.1750, 2.1750, 2.1750, 2.6100, 2.6100, 2.6100),
    ddq_max_rad_s2=(15.0, 7.5, 10.0, 12.5, 15.0, 20.0, 20.0),
    dddq_max_rad_s3=(7500.0, 3750.0, 5000.0, 6250.0, 7500.0, 10000.0, 10000.0),
    tau_max_nm=(87.0, 87.0, 87.0, 87.0, 12.0, 12.0, 12.0),
)

# Franka Research 3: Franka "Limits for Franka Research 3" (position-independent bounds; the
# datasheet additionally narrows dq near the position limits, which a 5 %-speed scan never reaches).
FR3 = RobotProfile(
    name="fr3",
    q_min_rad=(-2.7437, -1.7837, -2.9007, -3.0421, -2.8065, 0.5445, -3.0159),
    q_max_rad=(2.7437, 1.7837, 2.9007, -0.1518, 2.8065, 4.5169, 3.0159),
    dq_max_rad_s=(2.62, 2.62, 2.62, 2.62, 5.26, 4.18, 5.26),
    ddq_max_rad_s2=(10.0,) * N_JOINTS,
    dddq_max_rad_s3=(5000.0,) * N_JOINTS,
    tau_max_nm=(87.0, 87.0, 87.0, 87.0, 12.0, 12.0, 12.0),
)

PROFILES: dict[str, RobotProfile] = {"panda": PANDA, "fr3": FR3}

# Home configuration of the released lab scripts; the sphere centre sits below its flange.
HOME_Q_RAD: tuple[float, ...] = (0.15, -0.16, 0.22, -2.41, 0.10, 2.25, 0.6)

# The project's own Panda MJCF (bodies link0..link7 + flange, site "flange", actuator1..7).
PANDA_MJCF_PATH: Path = Path(str(files("raptar_twin.assets").joinpath("panda", "panda.xml")))


def get_profile(name: str) -> RobotProfile:
    """Look a profile up by name ("panda", "fr3"); unknown names raise UnknownChoiceError (a
    ValueError) listing the choices."""
    try:
        return PROFILES[name]
    except (KeyError, TypeError):
        raise UnknownChoiceError(unknown_choice("robot profile", name, PROFILES)) from None
