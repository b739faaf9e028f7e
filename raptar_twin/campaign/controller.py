"""The scan loop: Algorithms 1 and 2 as one controller, typed only against backend protocols.

Per point: plan from the robot's measured joint state, execute, wait until settled, then the
analyzer restarts MAX HOLD, dwells on the clock, fetches and extracts P_rx; the power is checked
against the scenario's link-budget bounds and the record is appended (fsync'd) to the journal
before observers hear of it. Unreachable points are journaled with their reason.

Faults are journaled as ``"fault"`` records where they happen. A recoverable one (a reflex the
robot's automatic error recovery clears, an analyzer timeout or malformed trace a new connection
clears) is recovered and the point tried again, up to ``[recovery] point_attempts``; a reading
outside the link-budget bounds is taken again after a wait when ``reacquire_invalid`` allows (a
DUT that dropped out). Anything else, or a failed recovery, stops the scan with the journal
intact; a resumed run continues it.

With ``[health]`` (``campaign.health``) a valid reading is also judged against the twin's
prediction at the executed joints: an implausible one is journaled as a fault and retaken
(``[health] retakes``), then journaled invalid. With a tie point the controller measures it
first, after every ``tie_every_points`` measurements and at the end; each tie is journaled, and
a bad one (drifted beyond ``tie_drift_db_max``, or no valid reading) re-queues the measurements
since the last good tie at the end of the queue; ``tie_requeues_max`` bad ties in a row stop the
scan as an instrument fault.

It never learns whether it drives the twin or the lab: everything it touches comes in through
``raptar_twin.backends.protocols``.
"""

from __future__ import annotations

import logging
import time
from collections import deque
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass

import numpy as np

from raptar_twin.backends.protocols import (
    AnalyzerSettings,
    Clock,
    ConvergedDwell,
    RobotBackend,
    ScanObserver,
    SpectrumAnalyzer,
)
from raptar_twin.campaign.health import TIE_INDEX, PlausibilityCheck, TieMonitor, tie_point
from raptar_twin.campaign.journal import Journal
from raptar_twin.campaign.stop_request import StopSignal
from raptar_twin.errors import InstrumentError, RobotFault, ScanStopped
from raptar_twin.motion.point_motion import MotionPlanner, PointMotion
from raptar_twin.records import PointRecord, TieRecord, check_completeness, utc_now_iso
from raptar_twin.rf.validity import check_power
from raptar_twin.scenario.grid import ScanPoint
from raptar_twin.scenario.spec import Scenario

log = logging.getLogger(__name__)

@dataclass(frozen=True)
class ScanOutcome:
    records: tuple[PointRecord, ...]
    complete: bool
    completeness_summary: str
    lab_time_s: float
    wall_s: float


def analyzer_settings(scenario: Scenario) -> AnalyzerSettings:
    acq = scenario.acquisition
    return AnalyzerSettings(center_hz=acq.center_freq_hz, span_hz=acq.span_hz, rbw_hz=acq.rbw_hz,
                            vbw_hz=acq.vbw_hz, sweep_points=acq.sweep_points,
                            reference_level_dbm=acq.reference_level_dbm, power_from=acq.power_from,
                            mixer_band=scenario.probe.mixer_band)


def converged_dwell(scenario: Scenario) -> ConvergedDwell:
    """The scenario's convergence-based dwell rule (``[acquisition] dwell = "adaptive"``)."""
    acq = scenario.acquisition
    return ConvergedDwell(min_s=acq.dwell_min_s, max_s=acq.dwell_max_s,
                          tolerance_db=acq.dwell_tolerance_db,
                          stable_reads=acq.dwell_stable_reads, poll_s=acq.dwell_poll_s,
                          band_hz=occupied_band_hz(scenario))


def occupied_band_hz(scenario: Scenario) -> tuple[float, float] | None:
    """An FMCW DUT's chirp band within the analyzer's span (None for a CW tone): where the
    MAX-HOLD trace must have filled before an adaptive dwell may stop."""
    e, acq = scenario.rig.dut.emission, scenario.acquisition
    if not e.fmcw or acq.dwell_converged_on == "peak":
        return None
    low = max(e.start_hz, acq.center_freq_hz - acq.span_hz / 2.0)
    high = min(e.stop_hz, acq.center_freq_hz + acq.span_hz / 2.0)
    return (low, high) if low < high else None


@dataclass(frozen=True)
class ScanDevices:
    """What a scan drives: the robot, the analyzer, and the clock both run on."""

    robot: RobotBackend
    analyzer: SpectrumAnalyzer
    clock: Clock


class ScanController:
    def __init__(self, scenario: Scenario, points: Sequence[ScanPoint], planner: MotionPlanner,
                 devices: ScanDevices, journal: Journal, observers: Iterable[ScanObserver] = (),
                 probe_position: Callable[[], np.ndarray] | None = None,
                 stop: StopSignal | None = None) -> None:
        self.scenario = scenario
        self.points = tuple(points)
        self.planner = planner
        self.devices = devices
        self.robot = devices.robot
        self.analyzer = devices.analyzer
        self.clock = devices.clock
        self.journal = journal
        self.observers = tuple(observers)
        self.probe_position = probe_position
        self.stop = stop  # set by another thread or a signal handler: stop before the next point
        self.plausibility: PlausibilityCheck | None = None  # see watch_health
        self.ties: TieMonitor | None = None

    def watch_health(self, plausibility: PlausibilityCheck | None, ties: bool) -> None:
        """Judge every reading with ``plausibility``; with ``ties``, take the scenario's tie
        point (its state rebuilt from the journal, so a resume continues it)."""
        self.plausibility = plausibility
        self.ties = TieMonitor(self.scenario.health, self.journal.records,
                               self.journal.ties) if ties else None

    def run(self, skip: frozenset[tuple[int, str]] = frozenset(),
            configure: bool = True) -> ScanOutcome:
        """Measure every point not in ``skip`` ((index, polarization) keys already settled)."""
        t_wall = time.perf_counter()
        if configure:
            log.info("configuring the analyzer")
            self.analyzer.configure(analyzer_settings(self.scenario))
        by_key = {p.scan_key: p for p in self.points}
        queue = deque(p for p in self.points if p.scan_key not in skip)
        if self.ties is not None and self.ties.needs_reference and queue:
            self._tie()
        while True:
            while queue:
                point = queue.popleft()
                if self.stop is not None and self.stop.is_set():
                    raise ScanStopped(f"stopped before point {point.index} on request")
                record, motion = self._measure_with_recovery(point)
                self._journal(record, motion)
                if self.ties is not None:
                    self.ties.settled()
                    if self.ties.due:
                        queue.extend(by_key[k] for k in self._tie() if k in by_key)
            # the end: a last tie vouches for what came after the one before
            if self.ties is None or not self.ties.since_tie:
                break
            queue.extend(by_key[k] for k in self._tie() if k in by_key)
            if not queue:
                break
        records = self.journal.records
        completeness = check_completeness(records, dict.fromkeys(p.index for p in self.points),
                                          self.scenario.grid.polarizations)
        return ScanOutcome(records, completeness.complete, completeness.summary(),
                           self.clock.now_s(), time.perf_counter() - t_wall)

    def _journal(self, record: PointRecord, motion: PointMotion | None) -> None:
        self.journal.append(record)
        _log_record(record)
        for obs in self.observers:
            obs.on_point(record, motion)

    def _measure_with_recovery(self, point: ScanPoint) -> tuple[PointRecord, PointMotion | None]:
        attempts = self.scenario.recovery.point_attempts
        for attempt in range(1, attempts + 1):
            for obs in self.observers:
                obs.on_point_start(point)
            log.info("point %d (phi %g, theta %g deg, r %g m): start, attempt %d of %d",
                     point.index, point.phi_deg, point.theta_deg, point.radius_m, attempt,
                     attempts)
            try:
                return self._measure(point)
            except (RobotFault, InstrumentError) as exc:
                self._journal(self._fault_record(point, str(exc)), None)
                if attempt == attempts or not self._recover(exc):
                    raise
        raise AssertionError("unreachable: the last attempt returns or raises")

    def _recover(self, exc: RobotFault | InstrumentError) -> bool:
        """Clear ``exc`` so the point can be tried again; False when it must stop the scan."""
        if isinstance(exc, RobotFault):
            if not exc.recoverable:
                return False
            self.robot.recover()
            self.robot.wait_settled()  # a reflex leaves the arm coasting to a stop
        else:
            self.analyzer.recover()
        return True

    def _fault_record(self, point: ScanPoint, reason: str) -> PointRecord:
        try:
            q = tuple(self.robot.joint_positions())
        except RobotFault:  # the link is gone: where the arm stopped is unknown
            q = None
        return PointRecord(index=point.index, phi_deg=point.phi_deg, theta_deg=point.theta_deg,
                           radius_m=point.radius_m, polarization=point.polarization,
                           status="fault", reason=reason,
                           lab_time_s=self.clock.now_s(), wall_time_utc=utc_now_iso(), q_rad=q)

    def _acquire(self, point: ScanPoint, retaken: Callable[[str], None] | None = None):
        """(acquisition, valid, reason) at the settled pose. A reading outside the link-budget
        bounds is taken again after a wait as often as ``reacquire_invalid`` allows, an
        implausible one as often as ``[health] retakes`` allows; each retake is journaled as a
        fault (``retaken``: told instead) and the last reading stands."""
        acq_cfg, policy, health = (self.scenario.acquisition, self.scenario.recovery,
                                   self.scenario.health)
        left = {"bounds": policy.reacquire_invalid, "plausibility": health.retakes}
        wait_s = {"bounds": policy.reacquire_wait_s, "plausibility": health.retake_wait_s}
        while True:
            acq = self._read(point)
            valid, reason = check_power(acq.power_dbm, acq_cfg.power_min_dbm,
                                        acq_cfg.power_max_dbm,
                                        noise_floor_dbm=acq.noise_floor_dbm,
                                        min_snr_db=acq_cfg.min_snr_db)
            kind = "bounds"
            if valid and self.plausibility is not None:
                dwell_s = acq.dwell_s if acq_cfg.adaptive else acq_cfg.dwell_s
                problem = self.plausibility.problem(point.polarization,
                                                    self.robot.joint_positions(), dwell_s,
                                                    acq.power_dbm)
                if problem is not None:
                    valid, reason, kind = False, problem, "plausibility"
            if valid or left[kind] == 0:
                return acq, valid, reason
            left[kind] -= 1
            note = f"{reason}; acquiring again in {wait_s[kind]:g} s"
            if retaken is None:
                self._journal(self._fault_record(point, note), None)
            else:
                retaken(note)
            self.clock.sleep(wait_s[kind])

    def _read(self, point: ScanPoint):
        try:
            if self.scenario.acquisition.adaptive:
                return self.analyzer.acquire_converged(converged_dwell(self.scenario), self.clock)
            return self.analyzer.acquire(self.scenario.acquisition.dwell_s, self.clock)
        except InstrumentError as exc:
            what = "tie point" if point.index == TIE_INDEX else f"point {point.index}"
            raise InstrumentError(f"{what}: {exc}") from exc

    def _tie(self) -> tuple[tuple[int, str], ...]:
        """Measure the tie point and journal it; what a bad tie re-queues (``tie_requeues_max``
        bad ties in a row stop the scan)."""
        ties = self.ties
        assert ties is not None
        point = tie_point(self.scenario.health, self.points[0].radius_m)
        power, problem = self._tie_reading(point)
        good, drift, reason = ties.judge(power, problem)
        requeued = () if good else ties.requeue_keys(self.journal.records)
        tie = TieRecord(number=len(ties.ties), phi_deg=point.phi_deg,
                        theta_deg=point.theta_deg, radius_m=point.radius_m, power_dbm=power,
                        drift_db=drift, good=good, lab_time_s=self.clock.now_s(),
                        records_before=len(self.journal.records),
                        wall_time_utc=utc_now_iso(), reason=reason, requeued=requeued)
        self.journal.append_tie(tie)
        ties.record(tie)
        log.info("tie %d: %s, %s dBm, drift %s dB%s", tie.number, "good" if good else "bad",
                 "-" if power is None else f"{power:.2f}",
                 "-" if drift is None else f"{drift:+.2f}",
                 f": {reason}; re-queued {len(requeued)} measurements" if not good else "")
        if ties.bad_in_row >= self.scenario.health.tie_requeues_max:
            raise InstrumentError(f"tie point: {ties.bad_in_row} bad ties in a row "
                                  f"({reason}); check the DUT")
        return requeued

    def _tie_reading(self, point: ScanPoint) -> tuple[float | None, str | None]:
        """(power dBm, problem) of the tie point, reached like any point; its retakes are
        logged (the tie record states the outcome). A recoverable fault is recovered and the
        tie tried again, up to ``[recovery] point_attempts``."""
        attempts = self.scenario.recovery.point_attempts
        for attempt in range(1, attempts + 1):
            motion = self.planner.plan_point(point, self.robot.joint_positions())
            if not motion.reachable:
                raise InstrumentError(f"tie point (phi {point.phi_deg:g}, theta "
                                      f"{point.theta_deg:g} deg) is unreachable: "
                                      f"{motion.reason}; choose another in [health]")
            try:
                self.robot.execute(motion.trajectory)
                self.robot.wait_settled()
                acq, valid, reason = self._acquire(
                    point, retaken=lambda note: log.info("tie point: %s", note))
                return acq.power_dbm, None if valid else reason
            except (RobotFault, InstrumentError) as exc:
                log.info("tie point: fault, attempt %d of %d: %s", attempt, attempts, exc)
                if attempt == attempts or not self._recover(exc):
                    raise
        raise AssertionError("unreachable: the last attempt returns or raises")

    def _measure(self, point: ScanPoint) -> tuple[PointRecord, PointMotion | None]:
        base = {"index": point.index, "phi_deg": point.phi_deg, "theta_deg": point.theta_deg,
                "radius_m": point.radius_m, "polarization": point.polarization}
        motion = self.planner.plan_point(point, self.robot.joint_positions())
        if not motion.reachable:
            return PointRecord(**base, status="unreachable", reason=motion.reason,
                               lab_time_s=self.clock.now_s(), wall_time_utc=utc_now_iso()), motion
        plan = motion.plan
        timing = {"planning_ms": plan.planning_time_s * 1e3, "planner": plan.planner,
                  "path_length_rad": plan.path_length_rad, "home_fallback": plan.home_fallback}
        try:
            t0 = self.clock.now_s()
            self.robot.execute(motion.trajectory)
            t1 = self.clock.now_s()
            self.robot.wait_settled()
            t2 = self.clock.now_s()
        except RobotFault as exc:
            raise RobotFault(f"point {point.index} (phi {point.phi_deg:g}, theta "
                             f"{point.theta_deg:g} deg): {exc}",
                             recoverable=exc.recoverable) from exc
        acq, valid, reason = self._acquire(point)
        t3 = self.clock.now_s()
        acq_cfg = self.scenario.acquisition
        dwell_s = acq.dwell_s if acq_cfg.adaptive else acq_cfg.dwell_s  # the dwell actually used
        probe = None if self.probe_position is None else tuple(self.probe_position())
        record = PointRecord(
            **base,
            status="measured" if valid else "invalid",
            power_dbm=acq.power_dbm,
            reason=reason,
            valid=valid,
            lab_time_s=t3,
            wall_time_utc=utc_now_iso(),
            motion_s=t1 - t0,
            settle_s=t2 - t1,
            dwell_s=dwell_s,
            acquire_s=max(t3 - t2 - dwell_s, 0.0),
            q_rad=tuple(self.robot.joint_positions()),
            probe_position_true_m=probe,
            noise_floor_dbm=acq.noise_floor_dbm,
            dwell_increments_db=acq.increments_db if acq_cfg.adaptive else None,
            **timing,
        )
        return record, motion


def _log_record(record: PointRecord) -> None:
    """One line per journaled record: what an operator reads back after a lab day."""
    if record.status == "fault":  # INFO as well: the CLI prints what stops a run
        log.info("point %d: fault at lab %.1f s: %s", record.index, record.lab_time_s,
                 record.reason)
    elif record.status == "unreachable":
        log.info("point %d: unreachable: %s", record.index, record.reason)
    else:
        floor = "-" if record.noise_floor_dbm is None else f"{record.noise_floor_dbm:.1f}"
        log.info("point %d: %s, %.2f dBm (noise floor %s dBm, dwell %s s) at lab %.1f s%s",
                 record.index, record.status, record.power_dbm, floor, record.dwell_s,
                 record.lab_time_s, f": {record.reason}" if record.reason else "")
