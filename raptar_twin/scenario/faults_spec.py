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
    ``dut_drop_at``: the DUT's output drops by ``dut_drop_db`` for ``dut_drop_s`` from the start
    of that point's acquisition (a radar module that reset into a low-power mode: the reading is
    well above the noise floor, only wrong). ``dut_drift_points = [first, end]``: from the first
    attempt at point ``first`` until the first attempt at point ``end`` the DUT's output drifts
    by ``dut_drift_db_per_s`` of lab time (a thermal excursion over a stretch of the scan).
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
    dut_drop_at: tuple[int, ...] = ()
    dut_drop_db: float = 20.0
    dut_drop_s: float = 60.0
    dut_drift_points: tuple[int, ...] = ()  # (first, end) or none
    dut_drift_db_per_s: float = -0.01

    @property
    def robot_faults(self) -> bool:
        return bool(self.reflex_at or self.reflex_probability or self.lost_link_at)

    @property
    def analyzer_faults(self) -> bool:
        return bool(self.analyzer_stall_at or self.garbled_trace_at or self.dut_off_at
                    or self.dut_drop_at or self.dut_drift_points)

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
        dut_drop_at=_point_indices(t, "dut_drop_at", points),
        dut_drop_db=t.number("dut_drop_db", d.dut_drop_db, gt=0.0, le=100.0),
        dut_drop_s=t.number("dut_drop_s", d.dut_drop_s, gt=0.0, le=3600.0),
        dut_drift_points=_stretch(t, "dut_drift_points", points),
        dut_drift_db_per_s=t.number("dut_drift_db_per_s", d.dut_drift_db_per_s, ge=-1.0,
                                    le=1.0),
    ))


def _stretch(t: Table, key: str, points: int) -> tuple[int, ...]:
    """``[first, end]``: point indices, first before end (end may be one past the last point:
    the stretch lasts to the end of the scan)."""
    value = t.get(key, [])
    if not isinstance(value, list):
        raise t.error(key, f"must be an array [first, end] of point indices, got "
                      f"{type_name(value)}")
    if not value:
        return ()
    if len(value) != 2:
        raise t.error(key, f"must have 2 elements [first, end], got {len(value)}")
    first = t.check_number(f"{key}[0]", value[0], integer=True, ge=0, lt=points)
    end = t.check_number(f"{key}[1]", value[1], integer=True, ge=0, le=points)
    if end <= first:
        raise t.error(key, f"end {end} must come after first {first}")
    return (first, end)


def read_recovery(t: Table) -> RecoverySpec:
    d = RecoverySpec()
    return t.finished(RecoverySpec(
        point_attempts=t.number("point_attempts", d.point_attempts, integer=True, ge=1, le=10),
        reacquire_invalid=t.number("reacquire_invalid", d.reacquire_invalid, integer=True,
                                   ge=0, le=10),
        reacquire_wait_s=t.number("reacquire_wait_s", d.reacquire_wait_s, ge=0.0, le=3600.0),
    ))
