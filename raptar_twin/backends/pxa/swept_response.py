"""What a swept analyzer's trace sees of an FMCW radar: the chirps meeting the sweeping LO.

The LO sweeps the span in the sweep time ``T_s``: trace point ``i`` (of ``N``) is the bucket of
time ``[t_n + i T_s / N, t_n + (i + 1) T_s / N)`` of sweep ``n`` (starting at ``t_n``), during
which the LO tunes through ``f_i +- d/2`` (``d = span / (N - 1)``, the bucket width), so the LO
moves at ``beta = N d / T_s``. A chirp at rate ``k`` (``rig.dut.emission``) meets the LO once:
the IF is then a linear FM of rate ``mu = k - beta`` through zero.

**Gaussian RBW filter and a linear FM** (closed form). The RBW filter's power response is
``|H(f)|^2 = exp(-4 ln2 (f / B)^2)`` (-3 dB at +-B/2, the X-series RBW definition), so its
impulse response is ``h(t) = sqrt(pi / a) exp(-a t^2)``, ``a = pi^2 B^2 / (2 ln2)``. For the
input ``exp(j pi mu t^2)`` the output is a Gaussian integral:

    y(t) = sqrt(a / (a - j pi mu)) exp(j pi mu t^2) exp(-(pi mu t)^2 / (a - j pi mu))

so the power envelope is ``|y|^2 = G exp(-2 c t^2)`` with

    G = (1 + (pi mu / a)^2)^(-1/2) = (1 + (2 ln2 mu / (pi B^2))^2)^(-1/2)
    c = a (pi mu)^2 / (a^2 + (pi mu)^2)

(the amplitude factor ``G^(1/2) = (1 + (alpha mu)^2)^(-1/4)``, ``alpha = 2 ln2 / (pi B^2)``).
A slow chirp (``mu << B^2``) traces the filter's shape in time (``G -> 1``); a fast one
(``mu >> B^2``) rings the impulse response, ``G -> pi B^2 / (2 ln2 mu)``: -0.39 dB at
``mu = B^2``, -10 dB at ``mu = 7.1 B^2``. The envelope is a Gaussian pulse of rms duration
``sigma_e = (4 c)^(-1/2)`` centred where the chirp crosses the LO.

**Video filter** (a modelling choice): a Gaussian low-pass on the detected power with
``|H_v(VBW)|^2 = 1/2``; its unit-area impulse response has ``sigma_v^2 = ln2 / (4 pi^2 VBW^2)``,
so the pulse stays Gaussian: ``sigma^2 = sigma_e^2 + sigma_v^2``, peak ``G sigma_e / sigma``.
Both filters are taken zero-phase (the instrument aligns its trace with the sweep).

**Detectors** read the pulse over a bucket's window: positive peak (POS; NORM and QPE show the
peak of a signal that rises and falls in the bucket) the pulse at the window point nearest its
centre; SAMP the value at the window's centre; NEG the farther edge; AVER/RAV/EAV the window's
mean power. A pulse reaches this many sigmas into the next buckets (``REACH_SIGMAS``) and never
into another sweep (the LO has moved on); a crossing outside the sweep is not seen, so the LO's
flyback, which truncates a pulse just past the sweep's end in the sweep's last bucket, is not
modelled. Neither are the chirp's switched edges (the scenario keeps chirps long against
1/RBW and wide against RBW).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.special import erf

from raptar_twin.analyzer_limits import lo_sweep_rate_hz_per_s
from raptar_twin.rf.emission import Emission

LN2 = math.log(2.0)
REACH_SIGMAS = 6.0
PEAK_DETECTORS = ("POS", "NORM", "QPE")
AVERAGE_DETECTORS = ("AVER", "RAV", "EAV")


def rbw_impulse_a(rbw_hz: float) -> float:
    """``a`` of the Gaussian RBW filter's impulse response ``exp(-a t^2)``."""
    return math.pi**2 * rbw_hz**2 / (2.0 * LN2)


def chirp_power_gain(rate_hz_per_s: float, rbw_hz: float) -> float:
    """Peak power of the RBW filter's response to a linear FM, relative to a CW tone."""
    x = 2.0 * LN2 * rate_hz_per_s / (math.pi * rbw_hz**2)
    return 1.0 / math.sqrt(1.0 + x * x)


def envelope_sigma_s(rate_hz_per_s: float, rbw_hz: float) -> float:
    """rms duration of the power envelope of the RBW filter's response to a linear FM."""
    a = rbw_impulse_a(rbw_hz)
    w2 = (math.pi * rate_hz_per_s) ** 2
    if w2 == 0.0:
        return math.inf  # a tone: no pulse
    c = a * w2 / (a * a + w2)
    return 1.0 / math.sqrt(4.0 * c)


def video_sigma_s(vbw_hz: float) -> float:
    """rms duration of the Gaussian video filter's impulse response."""
    return math.sqrt(LN2) / (2.0 * math.pi * vbw_hz)


@dataclass(frozen=True)
class SweptPulse:
    """The detected pulse one chirp crossing leaves: peak (relative to the CW level) and rms
    duration after the video filter."""

    peak: float
    sigma_s: float


def crossing_pulse(rate_hz_per_s: float, rbw_hz: float, vbw_hz: float) -> SweptPulse:
    sigma_e = envelope_sigma_s(rate_hz_per_s, rbw_hz)
    sigma = math.hypot(sigma_e, video_sigma_s(vbw_hz))
    return SweptPulse(chirp_power_gain(rate_hz_per_s, rbw_hz) * sigma_e / sigma, sigma)


@dataclass(frozen=True)
class LoSweep:
    """One sweep's settings: the first trace point's frequency, the bucket width, points, sweep
    time, the RBW and video filters and the detector."""

    first_hz: float
    bucket_hz: float
    points: int
    sweep_time_s: float
    rbw_hz: float
    vbw_hz: float
    detector: str = "POS"

    @classmethod
    def of(cls, center_hz: float, span_hz: float, points: int, sweep_time_s: float,
           rbw_hz: float, vbw_hz: float, detector: str = "POS") -> LoSweep:
        bucket = span_hz / (points - 1) if points > 1 else span_hz
        first = center_hz - span_hz / 2.0 if points > 1 else center_hz
        return cls(first, bucket, points, sweep_time_s, rbw_hz, vbw_hz, detector)

    @property
    def bucket_s(self) -> float:
        return self.sweep_time_s / self.points

    @property
    def rate_hz_per_s(self) -> float:
        return lo_sweep_rate_hz_per_s(self.bucket_hz * max(self.points - 1, 1), self.points,
                                      self.sweep_time_s)

    @property
    def lo_start_hz(self) -> float:
        """Where the LO is at the start of a sweep (half a bucket below the first point)."""
        return self.first_hz - self.bucket_hz / 2.0


def detected(detector: str, pulse: SweptPulse, centre_s: np.ndarray, w0_s: np.ndarray,
             w1_s: np.ndarray) -> np.ndarray:
    """What ``detector`` reads of pulses centred at ``centre_s`` over windows [w0, w1]."""
    sig = pulse.sigma_s
    if detector in AVERAGE_DETECTORS:
        r = math.sqrt(2.0) * sig
        mean = (erf((w1_s - centre_s) / r) - erf((w0_s - centre_s) / r)) * (
            sig * math.sqrt(math.pi / 2.0) / (w1_s - w0_s))
        return pulse.peak * mean
    if detector == "SAMP":
        d = centre_s - 0.5 * (w0_s + w1_s)
    elif detector == "NEG":
        d = np.maximum(np.abs(w0_s - centre_s), np.abs(w1_s - centre_s))
    else:  # positive peak
        d = np.maximum(np.maximum(w0_s - centre_s, centre_s - w1_s), 0.0)
    return pulse.peak * np.exp(-0.5 * (d / sig) ** 2)


def chirp_starts_s(emission: Emission, phase_s: float, t0_s: float, t1_s: float) -> np.ndarray:
    """Start times of every chirp active somewhere in [t0, t1] (frames start at ``phase_s``
    + j frame_period_s)."""
    e = emission
    j0 = math.floor((t0_s - phase_s - e.frame_period_s) / e.frame_period_s)
    j1 = math.ceil((t1_s - phase_s) / e.frame_period_s)
    frames = phase_s + e.frame_period_s * np.arange(j0, j1 + 1)
    starts = (frames[:, None] + e.chirp_repetition_s * np.arange(e.chirps_per_frame)).ravel()
    return starts[(starts + e.chirp_duration_s >= t0_s) & (starts <= t1_s)]


@dataclass(frozen=True)
class SweepEvents:
    """Per-(sweep, bucket) detected chirp power, relative to the CW level; pairs not listed
    saw no chirp. ``sweep`` counts from the first sweep asked for."""

    sweep: np.ndarray
    bucket: np.ndarray
    level: np.ndarray

    @classmethod
    def none(cls) -> SweepEvents:
        empty = np.zeros(0, dtype=np.int64)
        return cls(empty, empty, np.zeros(0))


def sweep_events(emission: Emission, phase_s: float, lo: LoSweep, first_start_s: float,
                 sweeps: int, band_hz: tuple[float, float]) -> SweepEvents:
    """The chirp crossings of ``sweeps`` back-to-back sweeps from ``first_start_s`` as detected
    bucket levels; crossings outside ``band_hz`` (the mixer's band) do not reach the IF."""
    e, T = emission, lo.sweep_time_s
    mu = e.chirp_rate_hz_per_s - lo.rate_hz_per_s
    pulse = crossing_pulse(mu, lo.rbw_hz, lo.vbw_hz)
    starts = chirp_starts_s(e, phase_s, first_start_s, first_start_s + sweeps * T)
    # Sweeps a chirp overlaps: from the one it starts in to the one it ends in.
    span = int(math.ceil(e.chirp_duration_s / T)) + 1
    n = np.floor((starts - first_start_s) / T).astype(np.int64)[:, None] + np.arange(span)
    tc = np.broadcast_to(starts[:, None], n.shape)
    keep = (n >= 0) & (n < sweeps)
    n, tc = n[keep], tc[keep]
    tn = first_start_s + n * T
    # Chirp f0 + k (t - tc) meets the LO f_lo + beta (t - tn):
    t_x = (lo.lo_start_hz - e.start_hz + e.chirp_rate_hz_per_s * tc - lo.rate_hz_per_s * tn) / mu
    f_x = lo.lo_start_hz + lo.rate_hz_per_s * (t_x - tn)
    ok = ((t_x >= tc) & (t_x <= tc + e.chirp_duration_s) & (t_x >= tn) & (t_x < tn + T)
          & (f_x >= band_hz[0]) & (f_x <= band_hz[1]))
    n, t_x, tn = n[ok], t_x[ok], tn[ok]
    tau = lo.bucket_s
    home = np.floor((t_x - tn) / tau).astype(np.int64)
    reach = min(int(math.ceil(REACH_SIGMAS * pulse.sigma_s / tau)), lo.points)
    offsets = np.arange(-reach, reach + 1)
    bucket = home[:, None] + offsets
    sweep = np.broadcast_to(n[:, None], bucket.shape)
    centre = np.broadcast_to(t_x[:, None], bucket.shape)
    valid = (bucket >= 0) & (bucket < lo.points)
    bucket, sweep, centre = bucket[valid], sweep[valid], centre[valid]
    w0 = first_start_s + sweep * T + bucket * tau
    level = detected(lo.detector, pulse, centre, w0, w0 + tau)
    return _strongest_per_pair(sweep, bucket, level, lo.points)


def _strongest_per_pair(sweep: np.ndarray, bucket: np.ndarray, level: np.ndarray,
                        points: int) -> SweepEvents:
    """One level per (sweep, bucket): the strongest crossing (chirps are T_r apart, far more
    than a pulse lasts, so a second one in the same window adds nothing visible)."""
    if not level.size:
        return SweepEvents.none()
    key = sweep.astype(np.int64) * points + bucket
    order = np.lexsort((-level, key))
    key, level = key[order], level[order]
    first = np.ones(key.size, dtype=bool)
    first[1:] = key[1:] != key[:-1]
    key, level = key[first], level[first]
    return SweepEvents(key // points, key % points, level)
