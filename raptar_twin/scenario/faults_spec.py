"""The ``[faults]`` and ``[recovery]`` sections: the faults the twin injects to rehearse a lab
day, and how the scan controller recovers from them."""

from __future__ import annotations

from dataclasses import dataclass

from raptar_twin.toml_table import Table, type_name


@dataclass(frozen=True)
class FaultSpec:
    """Faults the twin injects to rehearse a lab day (``[faults]``); point indices in scan order.

    Each fault fires once per run, on the first attempt at its point (a retried or resumed point
    is not hit again). ``reflex_*``: the arm stops half-way through the motion to the point and
    needs ``reflex_recovery_s`` of automatic error recovery; ``reflex_probability`` adds random
    reflexes per point, drawn from (seed, point). ``lost_link_at``: the robot link drops before
    the motion, which stops the scan (resume it). ``analyzer_stall_at``: the analyzer does not
    answer for ``analyzer_stall_s`` (wall time; a stall beyond the acquisition timeout is an
    instrument fault). ``garbled_trace_at``: one malformed trace. ``dut_off_at``: the DUT stops
    transmitting for ``dut_off_s`` of lab time from the start of that point's acquisition.
    """

    reflex_at: tuple[int, ...] = ()
    reflex_probability: float = 0.0
    reflex_recovery_s: float = 3.0
    lost_link_at: tuple[int, ...] = ()
    analyzer_stall_at: tuple[int, ...] = ()
    analyzer_stall_s: float = 2.0
    garbled_trace_at: tuple[int, ...] = ()
    dut_off_at: tuple[int, ...] = ()
    dut_off_s: float = 60.0

    @property
    def robot_faults(self) -> bool:
        return bool(self.reflex_at or self.reflex_probability or self.lost_link_at)

    @property
    def analyzer_faults(self) -> bool:
        return bool(self.analyzer_stall_at or self.garbled_trace_at or self.dut_off_at)

    @property
    def any(self) -> bool:
        return self.robot_faults or self.analyzer_faults


@dataclass(frozen=True)
class RecoverySpec:
    """How the scan controller recovers (``[recovery]``).

    ``point_attempts``: tries per point when a fault can be recovered (a reflex after the
    robot's automatic error recovery, an analyzer timeout or malformed trace after a new
    connection); then the scan stops with the journal intact. ``reacquire_invalid``: times a
    reading outside the link-budget bounds is taken again after ``reacquire_wait_s`` (a DUT that
    stopped transmitting for a while) before it is journaled as invalid; 0 journals it at once.
    """

    point_attempts: int = 3
    reacquire_invalid: int = 0
    reacquire_wait_s: float = 30.0


def _point_indices(t: Table, key: str, points: int) -> tuple[int, ...]:
    value = t.get(key, [])
    if not isinstance(value, list):
        raise t.error(key, f"must be an array of point indices, got {type_name(value)}")
    indices = tuple(t.check_number(f"{key}[{i}]", v, integer=True, ge=0, lt=points)
                    for i, v in enumerate(value))
    if len(set(indices)) != len(indices):
        raise t.error(key, "lists a point index twice")
    return indices


def read_faults(t: Table, points: int) -> FaultSpec:
    d = FaultSpec()
    return t.finished(FaultSpec(
        reflex_at=_point_indices(t, "reflex_at", points),
        reflex_probability=t.number("reflex_probability", d.reflex_probability, ge=0.0, le=0.5),
        reflex_recovery_s=t.number("reflex_recovery_s", d.reflex_recovery_s, ge=0.0, le=600.0),
        lost_link_at=_point_indices(t, "lost_link_at", points),
        analyzer_stall_at=_point_indices(t, "analyzer_stall_at", points),
        analyzer_stall_s=t.number("analyzer_stall_s", d.analyzer_stall_s, gt=0.0, le=60.0),
        garbled_trace_at=_point_indices(t, "garbled_trace_at", points),
        dut_off_at=_point_indices(t, "dut_off_at", points),
        dut_off_s=t.number("dut_off_s", d.dut_off_s, gt=0.0, le=3600.0),
    ))


def read_recovery(t: Table) -> RecoverySpec:
    d = RecoverySpec()
    return t.finished(RecoverySpec(
        point_attempts=t.number("point_attempts", d.point_attempts, integer=True, ge=1, le=10),
        reacquire_invalid=t.number("reacquire_invalid", d.reacquire_invalid, integer=True,
                                   ge=0, le=10),
        reacquire_wait_s=t.number("reacquire_wait_s", d.reacquire_wait_s, ge=0.0, le=3600.0),
    ))
