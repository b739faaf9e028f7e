"""DUT health while a scan runs: each reading against the twin's prediction, and the tie point.

The scenario's ``[health]`` (``scenario.health_spec``, where the thresholds are derived) asks for
two checks. :class:`PlausibilityCheck` predicts each co-polar reading at the joints the robot
executed (``campaign.twin_prediction``, the replay's predictor, for the as-built rig the
scenario states) and names a reading too far below its prediction; the controller retakes it.
:class:`TieMonitor` keeps the tie point's bookkeeping, rebuilt from the journal on resume: when
the next tie is due, the reference reading, the drift of a new reading from it, and what a bad
tie re-queues (the measurements settled since the last good tie).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from raptar_twin.records import (
    CO_POLARIZATION,
    TERMINAL_STATUSES,
    PointRecord,
    TieRecord,
    latest_by_key,
)
from raptar_twin.scenario.as_built import scenario_as_built
from raptar_twin.scenario.grid import ScanPoint
from raptar_twin.scenario.health_spec import HealthSpec
from raptar_twin.scenario.spec import Scenario

#: Statuses of a record that holds a reading a bad tie casts doubt on.
READINGS = ("measured", "invalid")
#: The tie point's index in the planner's eyes: no grid point has it.
TIE_INDEX = 1_000_000_000


@dataclass(frozen=True)
class Prediction:
    """The twin's expected reading (dBm) at a pose, its 1-sigma (dB) and the threshold (dB)
    below it that a plausible reading does not pass."""

    expected_dbm: float
    sigma_db: float
    threshold_db: float

    def problem(self, power_dbm: float) -> str | None:
        """Why ``power_dbm`` is implausible (None: it is plausible)."""
        below_db = self.expected_dbm - power_dbm
        if below_db <= self.threshold_db:
            return None
        return (f"implausible: {power_dbm:.2f} dBm is {below_db:.1f} dB below the twin's "
                f"prediction {self.expected_dbm:.2f} dBm (limit {self.threshold_db:.1f} dB)")


class PlausibilityCheck:
    """Each reading against the twin's prediction at its executed joints (see module doc)."""

    def __init__(self, scenario: Scenario) -> None:
        from raptar_twin.campaign.twin_prediction import TwinPredictor

        self.spec = scenario.health
        self.predictor = TwinPredictor.cached(scenario)
        self.as_built = scenario_as_built(scenario)

    def predict(self, q_rad: Sequence[float], dwell_s: float) -> Prediction:
        from raptar_twin.cell.joint_poses import poses_at_joints

        flange, _ = poses_at_joints(self.predictor.scene, np.asarray(q_rad, dtype=float))
        tone = self.predictor.tone_dbm([flange], self.as_built)
        mean, sigma = self.predictor.expected(tone, [self.predictor.sweeps_for(dwell_s)])
        return Prediction(float(mean[0]), float(sigma[0]), self.spec.threshold_db(float(sigma[0])))

    def problem(self, polarization: str, q_rad: Sequence[float] | None, dwell_s: float,
                power_dbm: float) -> str | None:
        """Why the reading is implausible, None when it is (or cannot be judged: a cross-polar
        reading is another measurand, and without executed joints there is no pose)."""
        if polarization != CO_POLARIZATION or q_rad is None:
            return None
        return self.predict(q_rad, dwell_s).problem(power_dbm)


def tie_point(spec: HealthSpec, first_radius_m: float) -> ScanPoint:
    """The tie point as the planner reaches it (co-polar, at ``tie_radius_m`` or the first grid
    point's radius)."""
    radius = spec.tie_radius_m if spec.tie_radius_m is not None else first_radius_m
    return ScanPoint(index=TIE_INDEX, phi_deg=spec.tie_phi_deg, theta_deg=spec.tie_theta_deg,
                     radius_m=radius)


class TieMonitor:
    """The tie point's state over a run, from the journal's records and ties so far."""

    def __init__(self, spec: HealthSpec, records: Sequence[PointRecord],
                 ties: Sequence[TieRecord]) -> None:
        self.spec = spec
        self.ties = list(ties)
        good = [t for t in self.ties if t.good]
        self.reference_dbm = good[0].power_dbm if good else None
        self.last_good_at = good[-1].records_before if good else 0
        after = self.ties[-1].records_before if self.ties else 0
        self.since_tie = sum(r.status in TERMINAL_STATUSES for r in records[after:])
        self.bad_in_row = 0
        for t in reversed(self.ties):
            if t.good:
                break
            self.bad_in_row += 1

    @property
    def needs_reference(self) -> bool:
        return self.reference_dbm is None

    def settled(self) -> None:
        """One more measurement settled since the last tie."""
        self.since_tie += 1

    @property
    def due(self) -> bool:
        return self.needs_reference or self.since_tie >= self.spec.tie_every_points

    def judge(self, power_dbm: float | None, problem: str | None) -> tuple[bool, float | None,
                                                                            str | None]:
        """(good, drift dB, reason) of a tie reading (``problem``: why the reading itself failed,
        None when it is a valid reading)."""
        if power_dbm is None or problem is not None:
            return False, None, problem or "no reading"
        if self.reference_dbm is None:
            return True, None, None
        drift = power_dbm - self.reference_dbm
        if abs(drift) <= self.spec.tie_drift_db_max:
            return True, drift, None
        return False, drift, (f"tie point drifted {drift:+.2f} dB from the reference "
                              f"{self.reference_dbm:.2f} dBm (limit "
                              f"{self.spec.tie_drift_db_max:g} dB)")

    def requeue_keys(self, records: Sequence[PointRecord]) -> tuple[tuple[int, str], ...]:
        """The measurements a bad tie now re-queues: the readings (valid or not) settled after
        the last good tie, in journal order; an unreachable point read nothing to doubt."""
        latest = latest_by_key(records)
        position = {id(r): n for n, r in enumerate(records)}
        keys = [k for k, r in latest.items()
                if r.status in READINGS and position[id(r)] >= self.last_good_at]
        return tuple(sorted(keys, key=lambda k: position[id(latest[k])]))

    def record(self, tie: TieRecord) -> None:
        """The tie ``tie`` was journaled: the state after it."""
        self.ties.append(tie)
        self.since_tie = 0
        if tie.good:
            if self.reference_dbm is None:
                self.reference_dbm = tie.power_dbm
            self.last_good_at = tie.records_before
            self.bad_in_row = 0
        else:  # what it re-queued is unsettled; what comes next is still since the last good
            self.bad_in_row += 1
