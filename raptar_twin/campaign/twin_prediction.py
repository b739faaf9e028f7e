"""The twin as a predictor of a reading: the RF model at journaled joints, for an as-built rig.

Forward kinematics of a point's executed joints (``q_rad``) in the nominal scene gives the flange
pose; the as-built bracket (nominal plus an error) turns it into the probe aperture's pose, the
as-built DUT pose is the nominal one displaced, and the scenario's RF model (multipath,
installation scatterers, near field: the twin's physics) gives the tone at the analyzer. What
the analyzer then *reads* is that tone through a MAX HOLD in receiver noise (``rf.reading``): the
prediction is the expected reading, and its 1-sigma spread (hold statistics, analyzer jitter,
DUT drift) is the noise model. The scan judges each reading's plausibility with it while it
runs; replay and calibration (``studies``) judge and fit whole runs.

The as-built values (``scenario.as_built.AsBuilt``) are parameters of every prediction; the
predictor itself starts from the nominal rig and a chain level of 0, whatever the scenario
states, so a calibration never sees the values a run was made with.
"""

from __future__ import annotations

import copy
import math
from collections.abc import Sequence
from dataclasses import dataclass, replace

import numpy as np

from raptar_twin.analyzer_limits import HOLD_COUNT_RANGE
from raptar_twin.backends.pxa.scpi import auto_sweep_time_s
from raptar_twin.cell.joint_poses import poses_at_joints
from raptar_twin.cell.scene import nominal_scene
from raptar_twin.geometry import invert, make_transform, offset_transform, roll_about_z
from raptar_twin.records import CO_POLARIZATION, PointRecord, latest_by_key
from raptar_twin.rf import build_rf_model
from raptar_twin.rf.patterns import DutPattern
from raptar_twin.rf.reading import ReadingModel, noise_mw_in_rbw
from raptar_twin.scenario.as_built import AsBuilt
from raptar_twin.scenario.grid import nominal_probe_poses
from raptar_twin.scenario.objects import rf_plates
from raptar_twin.scenario.spec import Scenario

NO_NOISE_MW = 1e-30  # noise switched off: a reading is the tone


@dataclass(frozen=True)
class PointInputs:
    """One measured point as the predictor needs it."""

    index: int
    measured_dbm: float
    flange_executed: np.ndarray  # FK of the journaled joints
    flange_planned: np.ndarray  # the commanded grid pose through the nominal bracket
    sweeps: int  # MAX-HOLD sweeps of its reading
    lab_time_s: float = 0.0  # when it was read (the DUT drift is correlated in time)


_PREDICTORS: dict[tuple[str, str], TwinPredictor] = {}


class TwinPredictor:
    """Expected readings of a scenario's cell at journaled joints, for any :class:`AsBuilt`."""

    def __init__(self, scenario: Scenario) -> None:
        self.scenario = scenario
        rig = scenario.rig
        # The chain level is a fitted parameter: the model itself has none.
        self.rf = replace(scenario.rf, chain_level_error_db=0.0)
        self.model = build_rf_model(self.rf, base_dir=scenario.base_dir,
                                    plates=rf_plates(rig, self.rf))
        self.scene = nominal_scene(rig)
        self.T_dut_nominal = self.scene.dut_pose()
        self.T_offset_nominal = offset_transform(*rig.bracket_euler_deg,
                                                 rig.bracket_translation_m)
        acq = scenario.acquisition
        self.sweep_time_s = auto_sweep_time_s(acq.span_hz, acq.rbw_hz, acq.vbw_hz,
                                              acq.sweep_points)
        noise = self.rf.noise_enabled
        self.noise_mw = noise_mw_in_rbw(self.rf.danl_dbm_per_hz, acq.rbw_hz) if noise \
            else NO_NOISE_MW
        self.jitter_sigma_db = self.rf.analyzer_jitter_sigma_db if noise else 0.0
        self.drift_sigma_db = self.rf.dut_drift_sigma_db if noise else 0.0
        self._models: dict[float, object] = {1.0: self.model}

    @classmethod
    def cached(cls, scenario: Scenario) -> TwinPredictor:
        """One predictor per scenario text (building the RF model takes a second or two)."""
        key = (scenario.hash, str(scenario.base_dir))
        if key not in _PREDICTORS:
            if len(_PREDICTORS) >= 8:
                _PREDICTORS.pop(next(iter(_PREDICTORS)))
            _PREDICTORS[key] = cls(scenario)
        return _PREDICTORS[key]

    # --- inputs ------------------------------------------------------------------------------
    def sweeps_for(self, dwell_s: float) -> int:
        low, high = HOLD_COUNT_RANGE
        return int(min(high, max(low, math.floor(dwell_s / self.sweep_time_s + 1e-9))))

    def inputs(self, records: Sequence[PointRecord], points) -> list[PointInputs]:
        """Inputs of the valid records that have executed joints (``points``: the run's
        journaled points, for the commanded poses)."""
        by_index = {p.index: p for p in points}
        # The co-polar readings: a cross-polar one is a different measurand of the same pose;
        # each measurement's effective reading (one a tie re-queued was taken again).
        latest = latest_by_key(records)
        valid = [r for r in records if r.valid and r.q_rad is not None
                 and getattr(r, "polarization", CO_POLARIZATION) == CO_POLARIZATION
                 and latest.get(r.scan_key) is r]
        targets = nominal_probe_poses(self.scenario, [by_index[r.index] for r in valid])
        to_flange = invert(self.T_offset_nominal)
        out = []
        for r, T_target in zip(valid, targets):
            flange, _ = poses_at_joints(self.scene, r.q_rad)
            # The scan may reach a target rolled 180 deg about the boresight (the same
            # measurement to a linearly polarized horn): the plan is the variant it executed.
            planned = min((roll_about_z(T_target, roll) @ to_flange for roll in (0.0, math.pi)),
                          key=lambda F: pose_deviation(flange, F)[1])
            out.append(PointInputs(r.index, float(r.power_dbm), flange.copy(), planned,
                                   self.sweeps_for(r.dwell_s), r.lab_time_s))
        return out

    # --- geometry ----------------------------------------------------------------------------
    def bracket(self, asb: AsBuilt) -> np.ndarray:
        rig = self.scenario.rig
        euler = np.add(rig.bracket_euler_deg, asb.bracket_rotation_deg)
        t = np.add(rig.bracket_translation_m, np.asarray(asb.bracket_translation_mm) * 1e-3)
        return offset_transform(*euler, t)

    def dut_pose(self, asb: AsBuilt) -> np.ndarray:
        shift = make_transform(None, np.asarray(asb.dut_offset_mm, dtype=float) * 1e-3)
        return shift @ self.T_dut_nominal

    def probe_poses(self, flanges: Sequence[np.ndarray], asb: AsBuilt) -> list[np.ndarray]:
        T_off = self.bracket(asb)
        return [F @ T_off for F in flanges]

    # --- RF ----------------------------------------------------------------------------------
    def _model(self, scale: float):
        if scale not in self._models:
            if not scale > 0:
                raise ValueError(f"dut_pattern_scale must be > 0, got {scale!r}")
            if self.rf.dut_pattern_file:
                raise ValueError("dut_pattern_scale needs the built-in DUT pattern")
            m = copy.copy(self.model)
            m.dut_pattern = DutPattern.from_config(replace(
                self.rf, dut_hpbw_e_deg=self.rf.dut_hpbw_e_deg * scale,
                dut_hpbw_h_deg=self.rf.dut_hpbw_h_deg * scale))
            if len(self._models) > 64:  # a fit visits many scales; keep the cache bounded
                self._models = {1.0: self.model}
            self._models[scale] = m
        return self._models[scale]

    def tone_dbm(self, flanges: Sequence[np.ndarray], asb: AsBuilt) -> np.ndarray:
        """Noise-free power at the analyzer (dBm) for probe flanges under ``asb``."""
        model = self._model(float(asb.dut_pattern_scale))
        T_dut = self.dut_pose(asb)
        tone = [model.link_budget(T, T_dut).total_power_dbm
                for T in self.probe_poses(flanges, asb)]
        return np.asarray(tone, dtype=float) + asb.chain_level_db

    def reading_model(self, sweeps: int) -> ReadingModel:
        return ReadingModel(self.noise_mw, sweeps, self.jitter_sigma_db, self.drift_sigma_db)

    def expected(self, tone_dbm: np.ndarray, sweeps: Sequence[int]) -> tuple[np.ndarray, np.ndarray]:
        """(expected reading dBm, 1-sigma dB) of each tone with its sweep count."""
        tone = np.asarray(tone_dbm, dtype=float)
        sweeps = np.asarray(sweeps, dtype=int)
        mean, sigma = np.empty_like(tone), np.empty_like(tone)
        for n in np.unique(sweeps):
            sel = sweeps == n
            rm = self.reading_model(int(n))
            mean[sel] = rm.expected_dbm(tone[sel])
            sigma[sel] = rm.sigma_db(tone[sel])
        return mean, sigma

    def covariance_db2(self, inputs: Sequence[PointInputs], sigma_db: np.ndarray) -> np.ndarray:
        """Covariance (dB^2) of the readings' errors about their expectations: independent
        parts (hold statistics, jitter) on the diagonal, the DUT drift as its Ornstein-Uhlenbeck
        covariance ``sigma^2 exp(-|dt| / tau)`` between readings (a slowly varying offset that
        a fit would otherwise mistake for geometry)."""
        sigma = np.asarray(sigma_db, dtype=float)
        drift = self.drift_sigma_db
        white = np.sqrt(np.maximum(sigma ** 2 - drift ** 2, 1e-12))
        t = np.array([p.lab_time_s for p in inputs], dtype=float)
        tau = self.rf.dut_drift_tau_s
        return np.diag(white ** 2) + drift ** 2 * np.exp(-np.abs(t[:, None] - t[None, :]) / tau)

    def predict(self, inputs: Sequence[PointInputs], asb: AsBuilt, *,
                planned: bool = False) -> tuple[np.ndarray, np.ndarray]:
        """(expected reading dBm, 1-sigma dB) at the executed (or the planned) flange poses."""
        flanges = [p.flange_planned if planned else p.flange_executed for p in inputs]
        return self.expected(self.tone_dbm(flanges, asb), [p.sweeps for p in inputs])


def pose_deviation(T_a: np.ndarray, T_b: np.ndarray) -> tuple[float, float]:
    """(position difference mm, rotation angle deg) between two poses."""
    d_mm = float(np.linalg.norm(T_a[:3, 3] - T_b[:3, 3]) * 1e3)
    R = T_a[:3, :3].T @ T_b[:3, :3]
    c = float(np.clip((np.trace(R) - 1.0) / 2.0, -1.0, 1.0))
    return d_mm, math.degrees(math.acos(c))
