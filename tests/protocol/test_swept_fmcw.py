"""The virtual PXA's trace of an FMCW radar against an independent time-domain simulation.

The oracle here does no algebra the emulator does: it samples the IF signal (the chirps mixed
with the swept LO) on a time grid, filters it through the Gaussian RBW filter by FFT, takes the
power envelope, filters that through the Gaussian video filter by FFT and takes each bucket's
positive peak. Only the instrument's definitions are shared: the RBW (-3 dB full width of the
power response), the VBW (-3 dB cut-off of the video low-pass), the bucket of point i is
[i T_s / N, (i+1) T_s / N) of the sweep with the LO moving from half a bucket below the first
point at N d / T_s, and the DUT's frame phase (which the emulator draws).
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.fft import next_fast_len

from raptar_twin.backends.clock import SimClock
from raptar_twin.backends.pxa.emulator import StaticPoseSource, VirtualPXA
from raptar_twin.rf import RfConfig, build_rf_model
from raptar_twin.rf.emission import Emission

from .conftest import probe_on_boresight

LN2 = math.log(2.0)
CENTER_HZ = 60.5e9
DANL_FLOOR_DBM_PER_HZ = -130.0  # RfConfig default


def emulator(emission: Emission, seed: int, *, span_hz: float, rbw_hz: float, vbw_hz: float,
             points: int, trace_type: str = "WRIT", detector: str = "POS") -> VirtualPXA:
    model = build_rf_model(RfConfig())
    e = VirtualPXA(model, StaticPoseSource(*probe_on_boresight(0.05)), SimClock(),
                   np.random.default_rng(seed), noise=False, emission=emission)
    for command in (":INIT:CONT 0", ":SENS:FEED EMIX", ":SENS:MIX:BAND V",
                    f":SENS:FREQ:CENT {CENTER_HZ}", f":SENS:FREQ:SPAN {span_hz}",
                    f":SENS:BAND:RES {rbw_hz}", f":SENS:BAND:VID {vbw_hz}", f":SENS:DET:TRAC1 {detector}",
                    f":TRAC1:TYPE {trace_type}", f":SENS:SWE:POIN {points}"):
        assert e.handle(command) is None
    assert e.handle(":SYST:ERR?") == b'+0,"No error"'
    return e


def cw_level_mw(e: VirtualPXA) -> float:
    T_probe, T_dut = e.pose_source.true_poses()
    return 10.0 ** (e.model.received_power_dbm(T_probe, T_dut, None) / 10.0)


def read_sweeps(e: VirtualPXA, count: int) -> tuple[np.ndarray, float, float]:
    """(trace mW, sequence start s, sweep time s) after a sequence of ``count`` sweeps."""
    t0 = e.clock.now_s()
    e.handle(f":SENS:AVER:COUN {count}")
    e.handle(":INIT:IMM")
    assert e.handle("*OPC?") == b"1"
    sweep_s = float(e.handle(":SENS:SWE:TIME?"))
    trace_dbm = np.array([float(v) for v in e.handle(":TRAC:DATA? TRACE1").decode().split(",")])
    return 10.0 ** (trace_dbm / 10.0), t0, sweep_s


def brute_force_sweep(emission: Emission, phase_s: float, t0_s: float, sweep_s: float, *,
                      span_hz: float, points: int, rbw_hz: float, vbw_hz: float,
                      level_mw: float, detector: str = "POS") -> np.ndarray:
    """Bucket powers (mW) of one sweep as ``detector`` reads them, simulated in the time domain."""
    bucket_hz = span_hz / (points - 1)
    lo_start = CENTER_HZ - span_hz / 2 - bucket_hz / 2
    beta = points * bucket_hz / sweep_s
    k = emission.bandwidth_hz / emission.chirp_duration_s
    mu = abs(k - beta)
    # Sample the IF wide enough to hold the chirp over the RBW filter's whole response (+-2/RBW:
    # exp(-a t^2) < 1e-7 beyond), then a smooth taper (time-bandwidth >= 100) to zero.
    f1 = mu * 2.0 / rbw_hz + 10 * rbw_hz
    f2 = f1 + max(10 * rbw_hz, 10 * math.sqrt(mu))
    tau = sweep_s / points
    per_bucket = 2 * int(math.ceil(1.25 * f2 * tau))  # even: a sample at each window's centre
    fs = per_bucket / tau
    pad = int(math.ceil(4.0 / rbw_hz * fs)) + int(math.ceil(8.0 / vbw_hz * fs))
    n = points * per_bucket
    total = next_fast_len(n + 2 * pad)
    t = t0_s + (np.arange(total) - pad) / fs
    u = t - t0_s
    x = np.zeros(t.size, dtype=complex)
    in_sweep = (u >= 0) & (u < sweep_s)
    j0 = math.floor((t0_s - phase_s) / emission.frame_period_s) - 1
    j1 = math.ceil((t0_s + sweep_s - phase_s) / emission.frame_period_s) + 1
    for j in range(j0, j1 + 1):
        for m in range(emission.chirps_per_frame):
            tc = phase_s + j * emission.frame_period_s + m * emission.chirp_repetition_s
            on = in_sweep & (t >= tc) & (t <= tc + emission.chirp_duration_s)
            if not on.any():
                continue
            tt, uu = t[on] - tc, u[on]
            f_if = emission.start_hz + k * tt - lo_start - beta * uu
            keep = np.abs(f_if) < f2
            cycles = (emission.start_hz * tt + 0.5 * k * tt**2 - lo_start * uu
                      - 0.5 * beta * uu**2)
            taper = np.where(np.abs(f_if) <= f1, 1.0,
                             0.5 * (1 + np.cos(math.pi * (np.abs(f_if) - f1) / (f2 - f1))))
            idx = np.flatnonzero(on)[keep]
            x[idx] += taper[keep] * np.exp(2j * math.pi * np.mod(cycles[keep], 1.0))
    f = np.fft.fftfreq(t.size, 1.0 / fs)
    y = np.fft.ifft(np.fft.fft(x) * np.exp(-2.0 * LN2 * (f / rbw_hz) ** 2))
    power = np.abs(y) ** 2
    video = np.fft.ifft(np.fft.fft(power) * np.exp(-0.5 * LN2 * (f / vbw_hz) ** 2)).real
    # a bucket's window is closed: it includes the sample at its end
    windows = np.concatenate([video[pad:pad + n].reshape(points, per_bucket),
                              video[pad + per_bucket * np.arange(1, points + 1)][:, None]], axis=1)
    if detector == "POS":
        return level_mw * windows.max(axis=1)
    if detector == "NEG":
        return level_mw * windows.min(axis=1)
    if detector == "AVER":  # trapezoid mean over the window
        return level_mw * (windows[:, 1:] + windows[:, :-1]).mean(axis=1) / 2
    assert detector == "SAMP" and per_bucket % 2 == 0
    return level_mw * windows[:, per_bucket // 2]


def inner(values: np.ndarray) -> np.ndarray:
    """The trace without its first and last bucket: a chirp crossing just outside the sweep
    rings into them in the simulation (the LO stops mid-response), and the model ignores
    crossings outside the sweep (the LO's flyback is not modelled)."""
    return values[1:-1]


def noise_mw(rbw_hz: float) -> float:
    return 10.0 ** ((DANL_FLOOR_DBM_PER_HZ + 10 * math.log10(rbw_hz)) / 10.0)


def chirp(rate: float, duration_s: float, repetition_s: float, per_frame: int,
          frame_s: float) -> Emission:
    bandwidth = rate * duration_s
    return Emission("fmcw", CENTER_HZ - bandwidth / 2, CENTER_HZ + bandwidth / 2, duration_s,
                    repetition_s, per_frame, frame_s)


# (RBW, VBW, span, points, chirp rate / RBW^2, chirp duration, repetition, chirps/frame, frame)
CASES = {
    "slow 0.3 RBW^2": (1e6, 1e6, 20e6, 1001, 0.3, 400e-6, 450e-6, 4, 2e-3),
    "at RBW^2, wide VBW": (1e6, 3e6, 50e6, 501, 1.0, 200e-6, 250e-6, 8, 2e-3),
    "LO-limited sweep 3 RBW^2": (1e6, 1e6, 2e9, 1001, 3.0, 1e-3, 1.2e-3, 3, 4e-3),
    "10 RBW^2, narrow VBW": (3e6, 1e6, 100e6, 1001, 10.0, 40e-6, 100e-6, 10, 1e-3),
    "bgt60-like 125 RBW^2": (1e6, 1e6, 100e6, 1001, 125.0, 32e-6, 100e-6, 10, 1.5e-3),
}


@pytest.mark.parametrize("case", list(CASES))
def test_a_sweep_of_chirps_matches_the_time_domain_simulation(case):
    rbw, vbw, span, points, rel_rate, dur, rep, per_frame, frame = CASES[case]
    emission = chirp(rel_rate * rbw**2, dur, rep, per_frame, frame)
    compared = 0
    for seed in (1, 2):
        e = emulator(emission, seed, span_hz=span, rbw_hz=rbw, vbw_hz=vbw, points=points)
        trace_mw, t0, sweep_s = read_sweeps(e, 1)
        brute = brute_force_sweep(emission, e.sweeper.dut_phase_s, t0, sweep_s, span_hz=span,
                                  points=points, rbw_hz=rbw, vbw_hz=vbw, level_mw=cw_level_mw(e))
        trace_mw, brute = inner(trace_mw), inner(brute)
        floor = noise_mw(rbw)
        above = brute > floor
        diff_db = 10 * np.log10(trace_mw[above]) - 10 * np.log10(brute[above] + floor)
        assert np.all(np.abs(diff_db) < 0.2), (case, seed, np.abs(diff_db).max())
        # and nothing lights up where the simulation saw no chirp
        assert np.all(trace_mw[brute < floor / 100] < 1.02 * floor)
        compared += int(above.sum())
    assert compared >= 4, f"{case}: only {compared} buckets above the floor"


def test_max_hold_over_sweeps_is_the_maximum_of_the_simulated_sweeps():
    rbw, vbw, span, points = 1e6, 3e6, 50e6, 501
    emission = chirp(2.0 * rbw**2, 200e-6, 230e-6, 6, 1.7e-3)
    e = emulator(emission, 7, span_hz=span, rbw_hz=rbw, vbw_hz=vbw, points=points,
                 trace_type="MAXH")
    trace_mw, t0, sweep_s = read_sweeps(e, 4)
    level = cw_level_mw(e)
    brute = np.max([brute_force_sweep(emission, e.sweeper.dut_phase_s, t0 + i * sweep_s, sweep_s,
                                      span_hz=span, points=points, rbw_hz=rbw, vbw_hz=vbw,
                                      level_mw=level) for i in range(4)], axis=0)
    trace_mw, brute = inner(trace_mw), inner(brute)
    floor = noise_mw(rbw)
    above = brute > floor
    assert above.sum() >= 8
    diff_db = 10 * np.log10(trace_mw[above]) - 10 * np.log10(brute[above] + floor)
    assert np.all(np.abs(diff_db) < 0.2), np.abs(diff_db).max()


@pytest.mark.parametrize("detector", ["SAMP", "NEG", "AVER"])
def test_the_other_detectors_read_the_simulated_pulses_as_defined(detector):
    """Sample: the window's centre; negative peak: its lowest point; average: its mean power."""
    # the negative peak needs pulses longer than a bucket to rise above the floor
    case = "slow 0.3 RBW^2" if detector == "NEG" else "10 RBW^2, narrow VBW"
    rbw, vbw, span, points, rel_rate, dur, rep, per_frame, frame = CASES[case]
    emission = chirp(rel_rate * rbw**2, dur, rep, per_frame, frame)
    e = emulator(emission, 4, span_hz=span, rbw_hz=rbw, vbw_hz=vbw, points=points,
                 detector=detector)
    trace_mw, t0, sweep_s = read_sweeps(e, 1)
    brute = brute_force_sweep(emission, e.sweeper.dut_phase_s, t0, sweep_s, span_hz=span,
                              points=points, rbw_hz=rbw, vbw_hz=vbw, level_mw=cw_level_mw(e),
                              detector=detector)
    trace_mw, brute = inner(trace_mw), inner(brute)
    floor = noise_mw(rbw)
    above = brute > floor
    assert above.sum() >= 4
    diff_db = 10 * np.log10(trace_mw[above]) - 10 * np.log10(brute[above] + floor)
    assert np.all(np.abs(diff_db) < 0.2), np.abs(diff_db).max()
