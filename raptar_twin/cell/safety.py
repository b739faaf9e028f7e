"""Live safety shadow: the measured joint state of the real arm, mirrored into the MuJoCo cell.

During a hardware motion the robot backend hands every polled joint state to
:meth:`SafetyShadow.check` (FrankaRobot: every 5 ms while franky runs the motion, and while it
settles). The shadow poses its own copy of the nominal scene at that state and runs the planner's
validity query (:class:`~raptar_twin.cell.collision.CollisionChecker`): every environment geom (table,
DUT fixture, riser, absorbers) carries a margin equal to the minimum clearance, so anything of the
robot or its tool closer than that produces a contact, and robot/tool self-contacts are checked
without margin (the bracket sits 0.9 mm above link6 by design). A contact raises
:class:`~raptar_twin.errors.SafetyViolation` naming the pair and the distance; the backend stops
the arm before it re-raises. franky-sim has no table or DUT, and the real arm's reflexes only
act after contact, so this is the cell's only proximity guard on lab day.

One check costs one ``mj_kinematics`` + ``mj_collision`` (tens of microseconds), far inside a
5 ms poll.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable
from dataclasses import dataclass

import numpy as np

from raptar_twin.cell.collision import CollisionChecker, Contact
from raptar_twin.cell.scene import Scene
from raptar_twin.errors import InvalidSetting, SafetyViolation


@dataclass(frozen=True)
class ShadowStop:
    """What the shadow saw when it stopped a motion."""

    q_rad: tuple[float, ...]  # the state that violated the clearance
    which: str  # "measured" or "commanded"
    contact: Contact
    cycle: int


class SafetyShadow:
    """Clearance monitor over measured joint states (one instance per robot connection)."""

    def __init__(self, scene: Scene, min_clearance_m: float, *,
                 extra_allowed: Iterable[tuple[str, str]] = (),
                 listener: Callable[[np.ndarray], None] | None = None) -> None:
        if not min_clearance_m >= 0.0:
            raise InvalidSetting(f"min_clearance_m must be >= 0, got {min_clearance_m!r}")
        self.scene = scene
        self.min_clearance_m = float(min_clearance_m)
        self.checker = CollisionChecker(scene, self.min_clearance_m, extra_allowed)
        self.listener = listener  # e.g. a viewer that draws the mirrored arm
        self.cycles = 0
        self.last_q_rad: np.ndarray | None = None
        self.stopped: ShadowStop | None = None

    def check(self, q_rad, q_commanded_rad=None) -> None:
        """Mirror ``q_rad`` (measured, rad, 7) into the scene; SafetyViolation below clearance.

        ``q_commanded_rad`` (the controller's current command, optional) is checked too: it
        leads the measured state by the tracking lag, so a violation ahead is caught before the
        arm itself gets there (and before a stop's hold-the-command brings it there).
        """
        q = np.asarray(q_rad, dtype=float)
        self.cycles += 1
        self.last_q_rad = q.copy()
        if self.listener is not None:
            self.listener(q)
        self._check_one(q, "measured")
        if q_commanded_rad is not None:
            self._check_one(np.asarray(q_commanded_rad, dtype=float), "commanded")

    def _check_one(self, q: np.ndarray, which: str) -> None:
        report = self.checker.check(q)
        if report.free:
            return
        worst = report.contacts[0]  # sorted by distance, closest (or deepest) first
        self.stopped = ShadowStop(tuple(map(float, q)), which, worst, self.cycles)
        raise SafetyViolation(self.describe(worst, which))

    def describe(self, contact: Contact, which: str = "measured") -> str:
        d_mm = contact.distance_m * 1000.0
        what = (f"penetrating by {-d_mm:.1f} mm" if contact.distance_m < 0
                else f"{d_mm:.1f} mm apart")
        return (f"safety shadow stopped the motion: {contact.geom_a} <-> {contact.geom_b} "
                f"{what} ({which} state), below the minimum clearance of "
                f"{self.min_clearance_m * 1000:.1f} mm")

    def clearance_m(self, q_rad, distmax_m: float = 0.2) -> float:
        """Exact smallest distance over all checked pairs (slow: for reports, not per cycle)."""
        return self.checker.clearance_m(np.asarray(q_rad, dtype=float), distmax_m)
