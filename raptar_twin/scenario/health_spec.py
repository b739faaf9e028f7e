"""The ``[health]`` section: how the scan tells a DUT that stopped transmitting, or drifted, from
data.

Two checks, as an antenna range makes them:

* **Plausibility of every reading.** The twin predicts each reading at the joints the robot
  executed (the RF model through the as-built rig, then the MAX-HOLD reading model of
  ``rf.reading``: the expected reading and its 1-sigma spread ``sigma_db`` from the hold
  statistics at that SNR, the analyzer's jitter and the DUT's drift). A reading more than

      threshold_db = plausibility_margin_db + plausibility_sigma * sigma_db

  below its prediction is implausible: journaled as a fault and retaken ``retakes`` times after
  ``retake_wait_s``, then journaled invalid. The derivation: the reading's error about its
  expectation is the noise model's, so ``plausibility_sigma`` = 6 puts the chance of a false
  alarm on one reading at the one-sided Gaussian tail beyond 6 sigma (1e-9), negligible over
  every shipped scenario's points and noise seeds; ``plausibility_margin_db`` = 6 dB covers what
  the noise model does not (a cell whose as-built rig is not yet calibrated: a pointing error
  near a pattern slope, multipath the model misses). With the shipped noise (sigma 0.11 dB at
  a strong reading, 0.55 dB at the noise floor) the threshold lies between 6.7 and 9.3 dB, so a
  DUT that reads 20 dB low is always caught while it reads above the noise floor, and one only
  one-sided: a reading above its prediction is no dropout.
* **A tie point.** One reference direction (``tie_phi_deg``, ``tie_theta_deg`` at
  ``tie_radius_m``; by default the boresight at the first grid point's radius) measured at the
  start, after every ``tie_every_points`` measurements and at the end. Its drift from the first
  good tie is journaled; beyond ``tie_drift_db_max`` the tie is bad and the measurements since the
  last good tie are measured again. ``tie_requeues_max`` bad ties in a row stop the scan (the DUT
  changed for good: the operator looks at it, then resumes). ``tie_drift_db_max`` = 1 dB is
  six times the spread of the difference of two tie readings (sqrt 2 x 0.11 dB at the shipped
  noise, the DUT's own drift included), so a healthy DUT never trips it.

``tie_every_points`` = 0 (the default) takes no tie point: a tie costs a motion and a dwell
every N points, so a scenario asks for it (``lab_day_rehearsal`` does). ``enabled = false``
switches both checks off.
"""

from __future__ import annotations

from dataclasses import dataclass

from raptar_twin.toml_table import Table

#: Most measurements between two ties (beyond any grid's points it means "never").
MAX_TIE_EVERY_POINTS = 100_000


@dataclass(frozen=True)
class HealthSpec:
    """DUT health monitoring (``[health]``), see the module doc."""

    enabled: bool = True
    plausibility_sigma: float = 6.0
    plausibility_margin_db: float = 6.0
    retakes: int = 2
    retake_wait_s: float = 30.0
    tie_every_points: int = 0
    tie_phi_deg: float = 0.0
    tie_theta_deg: float = 0.0
    tie_radius_m: float | None = None  # None: the first grid point's radius
    tie_drift_db_max: float = 1.0
    tie_requeues_max: int = 3

    @property
    def plausibility(self) -> bool:
        return self.enabled

    @property
    def ties(self) -> bool:
        return self.enabled and self.tie_every_points > 0

    def threshold_db(self, sigma_db: float) -> float:
        """How far below its prediction (dB) a reading with 1-sigma ``sigma_db`` may lie."""
        return self.plausibility_margin_db + self.plausibility_sigma * sigma_db


def read_health(t: Table) -> HealthSpec:
    d = HealthSpec()
    return t.finished(HealthSpec(
        enabled=t.boolean("enabled", d.enabled),
        plausibility_sigma=t.number("plausibility_sigma", d.plausibility_sigma, ge=1.0, le=100.0),
        plausibility_margin_db=t.number("plausibility_margin_db", d.plausibility_margin_db,
                                        ge=0.0, le=60.0),
        retakes=t.number("retakes", d.retakes, integer=True, ge=0, le=10),
        retake_wait_s=t.number("retake_wait_s", d.retake_wait_s, ge=0.0, le=3600.0),
        tie_every_points=t.number("tie_every_points", d.tie_every_points, integer=True, ge=0,
                                  le=MAX_TIE_EVERY_POINTS),
        tie_phi_deg=t.number("tie_phi_deg", d.tie_phi_deg, ge=-360.0, le=360.0),
        tie_theta_deg=t.number("tie_theta_deg", d.tie_theta_deg, ge=0.0, le=180.0),
        tie_radius_m=t.number("tie_radius_m", d.tie_radius_m, gt=0.0, le=2.0),
        tie_drift_db_max=t.number("tie_drift_db_max", d.tie_drift_db_max, gt=0.0, le=60.0),
        tie_requeues_max=t.number("tie_requeues_max", d.tie_requeues_max, integer=True, ge=1,
                                  le=100),
    ))
