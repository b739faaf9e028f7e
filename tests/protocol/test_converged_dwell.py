"""The convergence-based dwell: the real driver over pyvisa-py and a TCP socket against the
virtual PXA, whose trace is controlled through the probe pose it sees. A probe holding still
gives a flat MAX-HOLD trace (the dwell ends at dwell_min_s); a probe creeping toward the DUT
gives a rising one (the dwell runs to dwell_max_s)."""

from __future__ import annotations

import numpy as np
import pytest

from raptar_twin.backends.protocols import ConvergedDwell
from raptar_twin.backends.pxa.scpi import AnalyzerSettings

from .conftest import probe_on_boresight

RULE = ConvergedDwell(min_s=1.0, max_s=4.0, tolerance_db=0.05, stable_reads=3, poll_s=0.25)
APPROACH_M_PER_S = 0.002  # 2 mm/s at 5 cm: about +0.35 dB/s, far above the tolerance per read


class ApproachingProbe:
    """The probe moves toward the DUT along boresight as the twin clock advances."""

    def __init__(self, clock, start_radius_m: float = 0.05) -> None:
        self.clock, self.start_radius_m = clock, start_radius_m
        self.t0_s = clock.now_s()

    def true_poses(self):
        r = self.start_radius_m - APPROACH_M_PER_S * (self.clock.now_s() - self.t0_s)
        return probe_on_boresight(r)


def _sent(pxa) -> list[str]:
    sent: list[str] = []
    pxa.observer = lambda command, response: sent.append(command)
    return sent


def test_flat_trace_stops_at_dwell_min(bench_noisy):
    b = bench_noisy
    b.pxa.configure(AnalyzerSettings())
    sent = _sent(b.pxa)
    t0 = b.clock.now_s()
    a = b.pxa.acquire_converged(RULE, b.clock)
    assert a.dwell_s == pytest.approx(RULE.min_s)
    assert b.clock.now_s() - t0 == pytest.approx(RULE.min_s)  # lab time: the dwell, nothing more
    assert len(a.increments_db) == RULE.stable_reads
    assert all(0.0 <= d < RULE.tolerance_db for d in a.increments_db)
    expected = b.model.received_power_dbm(*b.poses.true_poses(), None)
    assert a.power_dbm == pytest.approx(expected, abs=0.5)
    # trigger once, read the trace every poll (1 s / 0.25 s = 4 reads), then stop the sweeps
    assert sent.count(":INIT:IMM") == 1 and sent.count(":TRAC:DATA? TRACE1") == 4
    assert sent[-1] == ":ABOR" and "*OPC?" not in sent
    assert b.pxa.pop_errors() == []


def test_rising_trace_waits_to_dwell_max(bench_noisy):
    b = bench_noisy
    b.emulator.pose_source = ApproachingProbe(b.clock)
    b.pxa.configure(AnalyzerSettings())
    t0 = b.clock.now_s()
    a = b.pxa.acquire_converged(RULE, b.clock)
    assert a.dwell_s == pytest.approx(RULE.max_s)
    assert b.clock.now_s() - t0 == pytest.approx(RULE.max_s)
    assert all(d > RULE.tolerance_db for d in a.increments_db)
    # the held level is the closest approach's: the hold kept what the probe saw last
    closest = b.model.received_power_dbm(*probe_on_boresight(0.05 - APPROACH_M_PER_S * RULE.max_s),
                                         None)
    assert a.power_dbm == pytest.approx(closest, abs=0.5)


def test_a_marker_reading_and_a_stopped_sequence_leave_the_next_acquisition_clean(bench_noisy):
    b = bench_noisy
    b.pxa.configure(AnalyzerSettings(power_from="marker", data_format="REAL,32"))
    first = b.pxa.acquire_converged(RULE, b.clock)
    fixed = b.pxa.acquire(1.0, b.clock)  # after :ABOR a fixed dwell works as before
    assert first.dwell_s == pytest.approx(RULE.min_s) and fixed.dwell_s == 1.0
    assert abs(first.power_dbm - fixed.power_dbm) < 0.5
    assert b.pxa.pop_errors() == []


def test_the_rule_is_validated_and_needs_k_flat_reads():
    with pytest.raises(ValueError, match="max_s"):
        ConvergedDwell(min_s=2.0, max_s=1.0)
    with pytest.raises(ValueError, match="stable_reads"):
        ConvergedDwell(stable_reads=0)
    with pytest.raises(ValueError, match="poll_s"):
        ConvergedDwell(poll_s=float("nan"))
    rule = ConvergedDwell(tolerance_db=0.05, stable_reads=3)
    assert not rule.converged([0.0, 0.0])  # fewer than k reads
    assert rule.converged([0.3, 0.0, 0.01, 0.04])
    assert not rule.converged([0.0, 0.0, 0.06, 0.0])
    assert not rule.converged(np.array([0.0, 0.05, 0.0]))  # the tolerance itself is growth


def _fmcw_bench(seed: int):
    """The real driver against a virtual PXA whose DUT is the BGT60TR13C preset, probe at 5 cm."""
    from raptar_twin.backends.clock import SimClock
    from raptar_twin.backends.pxa.driver import PxaAnalyzer
    from raptar_twin.backends.pxa.emulator import StaticPoseSource, VirtualPXA
    from raptar_twin.backends.pxa.server import serve_analyzer
    from raptar_twin.rf import RfConfig, build_rf_model
    from raptar_twin.rf.emission import BGT60TR13C

    clock = SimClock()
    emulator = VirtualPXA(build_rf_model(RfConfig()), StaticPoseSource(*probe_on_boresight(0.05)),
                          clock, np.random.default_rng(seed), emission=BGT60TR13C)
    server = serve_analyzer(emulator)
    return clock, server, PxaAnalyzer(server.resource_string, timeout_s=10.0)


def test_an_fmcw_band_must_fill_before_the_adaptive_dwell_stops():
    """The preset's chirps fill a 20 MHz, 4001-point trace (4 ms sweeps) over several seconds:
    the peak bin converges in the first second, the band does not. With the band, the dwell runs
    on until the band's mean held power has stopped growing, and then nearly every bucket holds
    the chirp."""
    settings = AnalyzerSettings(sweep_points=4001)  # 60.5 GHz, 20 MHz, RBW 1 MHz: chirp-filled
    band = (settings.center_hz - settings.span_hz / 2, settings.center_hz + settings.span_hz / 2)
    peak_only = ConvergedDwell(min_s=1.0, max_s=20.0)
    with_band = ConvergedDwell(min_s=1.0, max_s=20.0, band_hz=band)
    # what every bucket holds once filled: the crossing's peak (closed form, pinned against a
    # time-domain simulation in test_swept_fmcw) on the link budget's level
    from raptar_twin.backends.pxa.scpi import auto_sweep_time_s
    from raptar_twin.backends.pxa.swept_response import crossing_pulse
    from raptar_twin.rf import RfConfig, build_rf_model
    from raptar_twin.rf.emission import BGT60TR13C

    sweep_s = auto_sweep_time_s(settings.span_hz, settings.rbw_hz, settings.vbw_hz, 4001)
    lo_rate = settings.span_hz * 4001 / 4000 / sweep_s
    pulse = crossing_pulse(BGT60TR13C.chirp_rate_hz_per_s - lo_rate, settings.rbw_hz,
                           settings.vbw_hz)
    level_dbm = build_rf_model(RfConfig()).received_power_dbm(*probe_on_boresight(0.05), None)
    converged_dbm = level_dbm + 10 * np.log10(pulse.peak)
    used, filled = {}, {}
    for name, rule in (("peak", peak_only), ("band", with_band)):
        clock, server, pxa = _fmcw_bench(3)
        try:
            pxa.configure(settings)
            a = pxa.acquire_converged(rule, clock)
        finally:
            pxa.close()
            server.close()
        trace = np.asarray(a.trace_dbm)
        used[name] = a.dwell_s
        filled[name] = float(np.mean(trace >= converged_dbm - 0.5))
    assert used["peak"] < 3.0  # today's rule: done within seconds of dwell_min_s
    assert used["band"] > 2 * used["peak"]
    assert filled["band"] > 0.9 and filled["peak"] < 0.6, filled
