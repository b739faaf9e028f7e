"""Sweeps and traces of the virtual PXA: what the analyzer measures, on the twin clock.

Sweep time is ``K * span / (RBW * min(RBW, VBW))`` (swept-filter settling, K = 2) but at least
1 us per trace point. Single mode (``:INIT:CONT 0``): ``:INIT:IMM`` starts a sequence of
``:AVER:COUN`` sweeps (1 for a WRITE trace); waiting for it advances the clock by whatever is
still missing (the instrument "takes time"). Sweeps are materialized lazily, at the next query,
from the clock's elapsed time.

Trace types (Keysight semantics): MAX HOLD keeps the point-wise maximum; a settings change (and
``:INIT``) restarts the hold without clearing the trace (the first sweep after the restart
overwrites it); ``:TRAC:CLE`` clears to the bottom of the screen (RLEV - 100 dB). Averaging and
hold share ``:AVER:COUN``. Changing center/span/points re-grids and clears the trace.

Trace level: a CW tone at ``RfConfig.freq_hz`` whose power is ``RfModel`` at the pose source's
*current true* poses (sampled when sweeps are materialized; the twin holds still during a dwell)
+ DUT drift (OU-covariance process of the lab time, at the sequence start) + analyzer jitter
(one draw per hold), shaped by a Gaussian RBW filter, on a noise floor DANL + 10 log RBW. Noise
and the MAX-HOLD statistics come from ``rf.noise``. Random draws use ``rng`` (callers may
replace it per scan point for resume-exact runs); the drift is fixed at construction. The tone
is only visible through the external mixer (``:FEED EMIX``) in a band that contains it.
For a CW tone, detector and VBW only affect the sweep time.

An FMCW emission (``rf.emission``) is seen as the analyzer sees a radar: its chirps meet the
sweeping LO (``swept_response``: RBW and video filters, the detector per bucket) and the held
trace is built from those crossings (``fmcw_hold``); the DUT's frame timeline starts at a phase
drawn once at construction (after the drift), the only extra draw, so a CW tone's trace and
draws are exactly those without emissions.
"""

from __future__ import annotations

import math

import numpy as np

from raptar_twin.analyzer_limits import MIXER_BANDS_HZ
from raptar_twin.backends.protocols import Clock, ProbePoseSource
from raptar_twin.backends.pxa.fmcw_hold import fmcw_trace_mw
from raptar_twin.backends.pxa.injected_faults import InjectedFaults
from raptar_twin.backends.pxa.instrument_state import InstrumentState
from raptar_twin.backends.pxa.scpi import auto_sweep_time_s, trace_frequencies_hz
from raptar_twin.backends.pxa.swept_response import LoSweep, SweepEvents, sweep_events
from raptar_twin.rf.emission import Emission
from raptar_twin.rf.link_budget import RfModel
from raptar_twin.rf.noise import OuDrift, average_sweeps_mw, dbm_to_mw, held_trace_mw, noise_floor_dbm

FFT_AUTO_RBW_MAX_HZ = 210.0  # auto sweep type: FFT for a Gaussian RBW at or below this
#: An FMCW hold is built this many (sweep, bucket) pairs at a time.
FMCW_BLOCK_BUCKETS = 2_000_000
SCREEN_DEPTH_DB = 100.0  # 10 divisions x 10 dB/div: "bottom of the screen" below the reference level
_LN2 = math.log(2.0)


def fold_sweeps(held_mw: np.ndarray, fresh_mw: np.ndarray, state: InstrumentState,
                held_sweeps: int, new_sweeps: int) -> np.ndarray:
    """The trace after ``new_sweeps`` sweeps (``fresh_mw``) join the ``held_sweeps`` already in it."""
    if held_sweeps == 0 or state.trace_type == "WRIT":
        return fresh_mw
    if state.trace_type == "MAXH":
        return np.maximum(held_mw, fresh_mw)
    if state.trace_type == "MINH":
        return np.minimum(held_mw, fresh_mw)
    # AVER: weight old and new averages by their sweep counts (capped at the count), on the
    # scale of :AVER:TYPE (log-power, power or voltage)
    weights = np.array([min(held_sweeps, state.hold_count), min(new_sweeps, state.hold_count)])
    return average_sweeps_mw(np.stack([held_mw, fresh_mw]), weights, state.average_type)


class Sweeper:
    """The sweep sequence, the held trace and the physics that fills it."""

    def __init__(self, model: RfModel, pose_source: ProbePoseSource, clock: Clock,
                 rng: np.random.Generator, noise: bool, faults: InjectedFaults,
                 emission: Emission | None = None) -> None:
        self.model, self.pose_source, self.clock, self.rng = model, pose_source, clock, rng
        self.noise = bool(noise) and model.config.noise_enabled
        self.faults = faults
        self._drift = OuDrift(model.config.dut_drift_sigma_db, model.config.dut_drift_tau_s, rng)
        self.emission = emission or Emission()
        #: When the DUT's first frame starts (its frames are not synchronized with the sweeps).
        self.dut_phase_s = (float(rng.uniform(0.0, self.emission.frame_period_s))
                            if self.emission.fmcw else 0.0)
        self.preset()

    def preset(self) -> None:
        self.state = InstrumentState()
        self._seq_active = False
        self._seq_start_s = 0.0
        self._seq_total: float = 0
        self._seq_done = 0
        self._hold_done = 0
        self._jitter_db: float | None = None
        self.trace_mw = self.bottom_trace()

    def bottom_trace(self) -> np.ndarray:
        return np.full(self.state.sweep_points, dbm_to_mw(self.state.reference_level_dbm - SCREEN_DEPTH_DB))

    @property
    def sweep_time_s(self) -> float:
        s = self.state
        return auto_sweep_time_s(s.span_hz, s.rbw_hz, s.vbw_hz, s.sweep_points)

    def frequencies_hz(self) -> np.ndarray:
        s = self.state
        return trace_frequencies_hz(s.center_hz, s.span_hz, s.sweep_points)

    # --- the sequence --------------------------------------------------------------------------
    def restart_hold(self) -> None:
        # The jitter of the new hold is drawn when its first sweep materializes, so only sweeps
        # consume random draws (a resumed run re-sending a setting draws the same numbers).
        self._hold_done = 0
        self._jitter_db = None

    def start_sequence(self) -> None:
        s = self.state
        self._seq_active = True
        self._seq_start_s = self.clock.now_s()
        self.faults.sequence_started(self._seq_start_s)
        self._seq_done = 0
        self._seq_total = math.inf if s.continuous else (1 if s.trace_type == "WRIT" else s.hold_count)
        self.restart_hold()

    def stop_sequence(self) -> None:
        self._seq_active = False

    def abort(self) -> None:
        self.materialize()  # sweeps already done stay in the trace
        if self.state.continuous:
            self.start_sequence()  # a continuous sweep restarts at once
        else:
            self.stop_sequence()

    def settings_changed(self, regrid: bool) -> None:
        if regrid:
            self.trace_mw = self.bottom_trace()
        # A settings change restarts the hold (and a running sequence) without clearing the trace.
        if self._seq_active:
            self.start_sequence()
        else:
            self.restart_hold()

    def clear_trace(self) -> None:
        self.materialize()
        self.trace_mw = self.bottom_trace()
        self._hold_done = 0

    def pending(self) -> bool:
        """A single-sweep sequence still running (continuous sweeping is never 'pending')."""
        self.materialize()
        return self._seq_active and math.isfinite(self._seq_total)

    def wait(self) -> None:
        """Advance the clock to the end of a running single-sweep sequence."""
        self.materialize()
        if self._seq_active and math.isfinite(self._seq_total):
            remaining = self._seq_start_s + self._seq_total * self.sweep_time_s - self.clock.now_s()
            if remaining > 0:
                self.clock.sleep(remaining)
            self.materialize()

    def measure(self) -> None:
        """``:READ``: restart the sequence and wait (advancing the clock) until one measurement
        is done, 1 sweep for a WRITe trace or the average/hold number; a continuous sweep goes on."""
        self.materialize()
        self.start_sequence()
        sweeps = 1 if self.state.trace_type == "WRIT" else self.state.hold_count
        self.clock.sleep(sweeps * self.sweep_time_s)
        self.materialize()

    def sweep_type(self) -> str:
        """Swept (SWE) or FFT: the manual choice, or with auto the X-series rule for a Gaussian
        RBW filter, FFT at and below 210 Hz. The sweep time and the trace physics are those of the
        swept analysis in both (the FFT's own timing is not modeled)."""
        s = self.state
        if not s.sweep_type_auto:
            return s.sweep_type
        return "FFT" if s.rbw_hz <= FFT_AUTO_RBW_MAX_HZ else "SWE"

    # --- the physics ---------------------------------------------------------------------------
    def signal_trace_mw(self, freqs_hz: np.ndarray) -> np.ndarray:
        s, cfg = self.state, self.model.config
        low, high = MIXER_BANDS_HZ[s.mixer_band]
        p_mw = self.received_mw(low <= cfg.freq_hz <= high)
        if p_mw is None:
            return np.zeros_like(freqs_hz)
        shape = np.exp(-4.0 * _LN2 * ((freqs_hz - cfg.freq_hz) / s.rbw_hz) ** 2)  # -3 dB at +-RBW/2
        return p_mw * shape

    def received_mw(self, in_band: bool) -> float | None:
        """The CW-equivalent level at the analyzer (link budget, jitter, drift), or None when
        nothing reaches it (the RF input, out of the mixer's band, a silent DUT)."""
        cfg = self.model.config
        if self.state.input_port != "EMIX":
            return None  # the RF input does not reach 60 GHz
        if not in_band or self.faults.dut_silent(self._seq_start_s):
            return None
        if self._jitter_db is None:
            sigma = cfg.analyzer_jitter_sigma_db
            self._jitter_db = float(self.rng.normal(0.0, sigma)) if self.noise and sigma > 0 else 0.0
        T_probe, T_dut = self.pose_source.true_poses()
        p_dbm = self.model.received_power_dbm(T_probe, T_dut, None) + self._jitter_db
        p_dbm += self.faults.dut_offset_db(self._seq_start_s)
        if self.noise:
            p_dbm += self._drift.offset_db(self._seq_start_s)
        return float(dbm_to_mw(p_dbm))

    def fmcw_trace(self, first: int, sweeps: int, noise_mw: float) -> np.ndarray:
        """The trace of sweeps ``first .. first + sweeps`` of the sequence (FMCW)."""
        s, e = self.state, self.emission
        band = MIXER_BANDS_HZ[s.mixer_band]
        p_mw = self.received_mw(e.start_hz <= band[1] and e.stop_hz >= band[0])
        st = self.sweep_time_s
        lo = LoSweep.of(s.center_hz, s.span_hz, s.sweep_points, st, s.rbw_hz, s.vbw_hz, s.detector)
        events = SweepEvents.none() if p_mw is None else sweep_events(
            e, self.dut_phase_s, lo, self._seq_start_s + first * st, sweeps, band)
        return fmcw_trace_mw(events, sweeps, s.sweep_points, p_mw or 0.0, noise_mw,
                             s.trace_type, self.rng if self.noise else None)

    def materialize(self) -> None:
        """Fold the sweeps completed since the last call into the trace."""
        if not self._seq_active:
            return
        st = self.sweep_time_s
        completed = min(self._seq_total, math.floor((self.clock.now_s() - self._seq_start_s) / st + 1e-9))
        new = int(completed - self._seq_done)
        if new <= 0:
            return
        s = self.state
        noise_mw = float(dbm_to_mw(noise_floor_dbm(self.model.config.danl_dbm_per_hz, s.rbw_hz)))
        if self.emission.fmcw:
            # in blocks, so a long dwell's crossings never sit in memory at once (the hold
            # of the blocks is the hold of all their sweeps)
            block = max(1, FMCW_BLOCK_BUCKETS // s.sweep_points)
            for first in range(self._seq_done, self._seq_done + new, block):
                n = min(block, self._seq_done + new - first)
                fresh = self.fmcw_trace(first, n, noise_mw)
                self.trace_mw = fold_sweeps(self.trace_mw, fresh, s, self._hold_done, n)
                self._hold_done += n
        else:
            signal = self.signal_trace_mw(self.frequencies_hz())
            fresh = held_trace_mw(signal, noise_mw, new, s.trace_type,
                                  self.rng if self.noise else None, s.average_type)
            self.trace_mw = fold_sweeps(self.trace_mw, fresh, s, self._hold_done, new)
            self._hold_done += new
        self._seq_done = int(completed)
        if self._seq_done >= self._seq_total:
            self._seq_active = False
