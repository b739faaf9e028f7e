"""How a MAX-HOLD trace of an FMCW radar fills, against an independent Monte-Carlo; the
channel power of a filled chirp against its closed form; the noisy hold against sampled
sweeps.

The Monte-Carlo does not solve for crossings: it samples each sweep on a fine time grid, finds
where the chirp's frequency passes the LO's (sign changes of their difference) and marks every
bucket whose window lies within the pulse's 0.5 dB half-width of such a time, over many random
frame phases. Its pulse width and peak are written here from the Gaussian-filter closed form.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from raptar_twin.backends.clock import SimClock
from raptar_twin.backends.pxa.channel_power import channel_power_dbm
from raptar_twin.backends.pxa.emulator import StaticPoseSource, VirtualPXA
from raptar_twin.rf import RfConfig, build_rf_model
from raptar_twin.rf.emission import Emission

from .conftest import probe_on_boresight

LN2 = math.log(2.0)
CENTER_HZ = 60.5e9
RBW_HZ = VBW_HZ = 1e6
SPAN_HZ, POINTS = 20e6, 101
SWEEP_S = 101e-6  # auto-coupled: 1 us per point beats 2 span / RBW^2 = 40 us
NOISE_MW = 10 ** ((-130.0 + 60.0) / 10)  # DANL -130 dBm/Hz in 1 MHz
WITHIN_DB = 0.5
SWEEPS = 50


def radar(duty: str) -> Emission:
    """4 GHz chirps of 25 us, 8 per frame, at duty cycles 100 / 50 / 10 %."""
    repetition_s, frame_s = {"100%": (25e-6, 200e-6), "50%": (50e-6, 400e-6),
                             "10%": (25e-6, 2e-3)}[duty]
    e = Emission("fmcw", CENTER_HZ - 2e9, CENTER_HZ + 2e9, 25e-6, repetition_s, 8, frame_s)
    assert e.duty_cycle == pytest.approx(float(duty.rstrip("%")) / 100)
    return e


def emulator(emission: Emission, seed: int, noise: bool = False, span_hz: float = SPAN_HZ,
             points: int = POINTS) -> VirtualPXA:
    e = VirtualPXA(build_rf_model(RfConfig()), StaticPoseSource(*probe_on_boresight(0.05)),
                   SimClock(), np.random.default_rng(seed), noise=noise, emission=emission)
    for command in (":INIT:CONT 0", ":SENS:FEED EMIX", ":SENS:MIX:BAND V",
                    f":SENS:FREQ:CENT {CENTER_HZ}", f":SENS:FREQ:SPAN {span_hz}",
                    f":SENS:BAND:RES {RBW_HZ}", f":SENS:BAND:VID {VBW_HZ}",
                    ":SENS:DET:TRAC1 POS", ":TRAC1:TYPE MAXH", f":SENS:SWE:POIN {points}"):
        assert e.handle(command) is None
    return e


def trace_mw(e: VirtualPXA) -> np.ndarray:
    return 10 ** (np.array([float(v) for v in e.handle(":TRAC:DATA? TRACE1").decode().split(",")]) / 10)


def cw_level_mw(e: VirtualPXA) -> float:
    T_probe, T_dut = e.pose_source.true_poses()
    return 10.0 ** (e.model.received_power_dbm(T_probe, T_dut, None) / 10.0)


def pulse(rate_hz_per_s: float) -> tuple[float, float]:
    """(peak relative to the tone, rms duration s) of the detected pulse of a linear FM through
    the Gaussian RBW filter (power response exp(-4 ln2 (f/B)^2)) and the Gaussian video filter
    (|H(VBW)|^2 = 1/2): y(t) = int h(u) x(t - u) du with h = exp(-a u^2) is a Gaussian integral."""
    a = math.pi**2 * RBW_HZ**2 / (2 * LN2)
    w = math.pi * rate_hz_per_s
    gain = 1 / math.sqrt(1 + (w / a) ** 2)
    var_env = (a * a + w * w) / (4 * a * w * w)
    var_video = LN2 / (4 * math.pi**2 * VBW_HZ**2)
    return gain * math.sqrt(var_env / (var_env + var_video)), math.sqrt(var_env + var_video)


def lo_rate_hz_per_s() -> float:
    return POINTS * SPAN_HZ / (POINTS - 1) / SWEEP_S


def monte_carlo_fill(emission: Emission, level_mw: float, phases: np.ndarray) -> np.ndarray:
    """Mean fraction of buckets within WITHIN_DB of the converged trace after 1..SWEEPS sweeps."""
    k = emission.bandwidth_hz / emission.chirp_duration_s
    beta = lo_rate_hz_per_s()
    peak, sigma = pulse(k - beta)
    full = peak * level_mw + NOISE_MW
    need = full * 10 ** (-WITHIN_DB / 10) - NOISE_MW  # signal a bucket must show
    half_width_s = sigma * math.sqrt(2 * math.log(peak * level_mw / need))
    tau = SWEEP_S / POINTS
    lo_start = CENTER_HZ - SPAN_HZ / 2 - SPAN_HZ / (POINTS - 1) / 2
    grid = np.arange(0.0, SWEEP_S, tau / 40)
    curves = np.zeros((phases.size, SWEEPS))
    for p, phase in enumerate(phases):
        filled = np.zeros(POINTS, dtype=bool)
        for n in range(SWEEPS):
            t = n * SWEEP_S + grid
            for j in range(int((t[0] - phase) // emission.frame_period_s) - 1,
                           int((t[-1] - phase) // emission.frame_period_s) + 1):
                for m in range(emission.chirps_per_frame):
                    tc = phase + j * emission.frame_period_s + m * emission.chirp_repetition_s
                    on = (t >= tc) & (t <= tc + emission.chirp_duration_s)
                    if on.sum() < 2:
                        continue
                    tt = t[on]
                    gap = emission.start_hz + k * (tt - tc) - (lo_start + beta * (tt - n * SWEEP_S))
                    for i in np.flatnonzero(np.sign(gap[:-1]) != np.sign(gap[1:])):
                        t_x = tt[i] - gap[i] * (tt[i + 1] - tt[i]) / (gap[i + 1] - gap[i])
                        lo_b = math.floor((t_x - half_width_s - n * SWEEP_S) / tau)
                        hi_b = math.floor((t_x + half_width_s - n * SWEEP_S) / tau)
                        filled[max(lo_b, 0):min(hi_b, POINTS - 1) + 1] = True
            curves[p, n] = filled.mean()
    return curves.mean(axis=0)


def emulator_fill(emission: Emission, seeds: range) -> tuple[np.ndarray, float]:
    curves = []
    for seed in seeds:
        e = emulator(emission, seed)
        level = cw_level_mw(e)
        peak, _ = pulse(emission.chirp_rate_hz_per_s - lo_rate_hz_per_s())
        full = peak * level + NOISE_MW
        e.handle(f":SENS:AVER:COUN {SWEEPS}")
        e.handle(":INIT:IMM")
        assert float(e.handle(":SENS:SWE:TIME?")) == pytest.approx(SWEEP_S)
        curve = []
        for _ in range(SWEEPS):
            e.clock.sleep(SWEEP_S)
            curve.append(float(np.mean(trace_mw(e) >= full * 10 ** (-WITHIN_DB / 10))))
        curves.append(curve)
    return np.mean(curves, axis=0), level


@pytest.mark.parametrize("duty", ["100%", "50%", "10%"])
def test_max_hold_fills_as_the_monte_carlo_says(duty):
    emission = radar(duty)
    fill, level = emulator_fill(emission, range(24))
    mc = monte_carlo_fill(emission, level, np.random.default_rng(99).uniform(
        0.0, emission.frame_period_s, 150))
    assert np.max(np.abs(fill - mc)) < 0.05, (duty, np.round(fill[::7], 3), np.round(mc[::7], 3))
    assert fill[-1] > 0.2 and fill[0] < fill[-1]  # it fills, but not at once


def test_a_long_hold_converges_to_the_pulse_peak_in_every_bucket():
    emission = radar("50%")
    e = emulator(emission, 3)
    e.handle(":SENS:AVER:COUN 3000")
    e.handle(":INIT:IMM")
    e.handle("*OPC?")
    peak, _ = pulse(emission.chirp_rate_hz_per_s - lo_rate_hz_per_s())
    expected_dbm = 10 * math.log10(peak * cw_level_mw(e) + NOISE_MW)
    assert np.allclose(10 * np.log10(trace_mw(e)), expected_dbm, atol=0.01)


def test_channel_power_of_a_filled_chirp_is_its_closed_form():
    from raptar_twin.rf.emission import BGT60TR13C

    span_hz, points = 5e9, 1001  # 58-63 GHz around the preset's 58.5-62.5 GHz chirp
    e = emulator(BGT60TR13C, 11, span_hz=span_hz, points=points)
    e.handle(":SENS:AVER:COUN 10000")  # 100 s of 10 ms sweeps: every bucket of the band held
    e.handle(":INIT:IMM")
    e.handle("*OPC?")
    sweep_s = float(e.handle(":SENS:SWE:TIME?"))
    assert sweep_s == pytest.approx(2 * span_hz / RBW_HZ**2)
    trace_dbm = 10 * np.log10(trace_mw(e))
    beta = points * span_hz / (points - 1) / sweep_s
    peak, _ = pulse(BGT60TR13C.chirp_rate_hz_per_s - beta)
    level = cw_level_mw(e)
    freqs = CENTER_HZ - span_hz / 2 + span_hz * np.arange(points) / (points - 1)
    inner = (freqs > BGT60TR13C.start_hz + 5e6) & (freqs < BGT60TR13C.stop_hz - 5e6)
    assert np.allclose(trace_dbm[inner], 10 * math.log10(peak * level + NOISE_MW), atol=0.05)
    band = (BGT60TR13C.start_hz, BGT60TR13C.stop_hz)
    # Analytic: the held peak over the chirp's bandwidth per Gaussian noise bandwidth, plus the
    # noise floor's own density over the band.
    enbw_hz = RBW_HZ * math.sqrt(math.pi / (4 * LN2))
    analytic_mw = (peak * level + NOISE_MW) * BGT60TR13C.bandwidth_hz / enbw_hz
    measured = channel_power_dbm(trace_dbm, CENTER_HZ, span_hz, RBW_HZ, band)
    assert abs(measured - 10 * math.log10(analytic_mw)) < 0.3, (measured, 10 * math.log10(analytic_mw))


def test_a_noisy_max_hold_is_distributed_as_the_maximum_of_its_single_sweeps():
    """MAX HOLD draws one noise maximum per bucket for the chirp-free sweeps and one draw per
    chirp-lit sweep; the oracle holds single (WRITE) sweeps, each with its own noise, and takes
    their maximum. Pooled over DUT phases the two must be one distribution."""
    from scipy.stats import ks_2samp

    emission, sweeps = radar("50%"), 30
    held, single_max = [], []
    for seed in range(60):
        e = emulator(emission, seed, noise=True)
        e.handle(f":SENS:AVER:COUN {sweeps}")
        e.handle(":INIT:IMM")
        e.handle("*OPC?")
        held.append(10 * np.log10(trace_mw(e)))
        w = emulator(emission, 1000 + seed, noise=True)
        w.handle(":TRAC1:TYPE WRIT")
        reads = []
        for _ in range(sweeps):
            w.handle(":INIT:IMM")
            w.handle("*OPC?")
            reads.append(10 * np.log10(trace_mw(w)))
        single_max.append(np.max(reads, axis=0))
    held, single_max = np.concatenate(held), np.concatenate(single_max)
    lit = held > -60.0
    assert 0.05 < lit.mean() < 0.95  # both chirp-lit and noise-only buckets are in the sample
    assert ks_2samp(held, single_max).pvalue > 1e-3
    # and the noise-only part is the maximum of `sweeps` exponential draws: median n ln(1/ (1 - 2^-1/N))
    median_dbm = 10 * math.log10(NOISE_MW * -math.log(1 - 0.5 ** (1 / sweeps)))
    assert np.median(held[held < -62.0]) == pytest.approx(median_dbm, abs=0.3)
