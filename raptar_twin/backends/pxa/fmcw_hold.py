"""The trace after a run of sweeps of an FMCW emission: the detected chirp levels of each
(sweep, bucket) (``swept_response.sweep_events``) with receiver noise, per trace type.

Each sweep shows in each bucket its chirp level plus complex Gaussian noise (``rf.noise``).
MAX HOLD over ``n`` sweeps is exact and cheap: the sweeps of a bucket that saw no chirp are one
draw of the maximum of that many noise-only sweeps (inverse transform, as for a tone), each
sweep that saw a chirp one draw of its own; the bucket shows the larger. MIN HOLD is the same
with the minimum; WRITE is the last sweep; AVERAGE simulates the last
``AVERAGE_SIM_SWEEPS_MAX`` sweeps one by one (log-power average). Without noise (``rng``
None) each sweep shows its chirp level plus the mean noise power.
"""

from __future__ import annotations

import math

import numpy as np

from raptar_twin.backends.pxa.swept_response import SweepEvents
from raptar_twin.rf.noise import AVERAGE_SIM_SWEEPS_MAX, dbm_to_mw, mw_to_dbm, tone_plus_noise_isf

_TINY = np.finfo(float).tiny


def _uniforms(rng: np.random.Generator, n: int) -> np.ndarray:
    u = rng.random(n)
    return np.where(u > 0.0, u, _TINY)


def fmcw_trace_mw(events: SweepEvents, sweeps: int, points: int, signal_mw: float,
                  noise_mw: float, trace_type: str, rng: np.random.Generator | None) -> np.ndarray:
    """The trace (mW per bucket) of ``sweeps`` sweeps whose chirp levels are ``events`` (relative
    to ``signal_mw``, the CW level the link budget gives)."""
    level_mw = events.level * signal_mw
    if trace_type == "WRIT":
        last = events.sweep == sweeps - 1
        return _one_sweep(events.bucket[last], level_mw[last], points, noise_mw, rng)
    if trace_type == "AVER":
        return _average(events, level_mw, sweeps, points, noise_mw, rng)
    use_max = trace_type == "MAXH"
    counts = np.bincount(events.bucket, minlength=points)
    if rng is None:
        # per bucket: the extreme of the chirp levels, and of 0 if some sweep saw no chirp
        out = np.zeros(points) if use_max else np.full(points, np.inf)
        (np.maximum if use_max else np.minimum).at(out, events.bucket, level_mw)
        if not use_max:
            out[counts < sweeps] = 0.0
        return out + noise_mw
    quiet = sweeps - counts
    u = _uniforms(rng, points)
    with np.errstate(divide="ignore"):
        root = np.log(u) / np.maximum(quiet, 1)
    q = -np.expm1(root) if use_max else np.exp(root)
    q = np.clip(q, _TINY, 1.0 - np.finfo(float).eps)
    out = tone_plus_noise_isf(q, np.zeros(points), noise_mw)
    if not use_max:
        out[quiet == 0] = np.inf
    else:
        out[quiet == 0] = 0.0
    if events.level.size:
        drawn = tone_plus_noise_isf(_uniforms(rng, events.level.size), level_mw, noise_mw)
        (np.maximum if use_max else np.minimum).at(out, events.bucket, drawn)
    return out


def _one_sweep(bucket: np.ndarray, level_mw: np.ndarray, points: int, noise_mw: float,
               rng: np.random.Generator | None) -> np.ndarray:
    s = np.zeros(points)
    np.maximum.at(s, bucket, level_mw)
    if rng is None:
        return s + noise_mw
    return tone_plus_noise_isf(_uniforms(rng, points), s, noise_mw)


def _average(events: SweepEvents, level_mw: np.ndarray, sweeps: int, points: int,
             noise_mw: float, rng: np.random.Generator | None) -> np.ndarray:
    k = min(sweeps, AVERAGE_SIM_SWEEPS_MAX)
    recent = events.sweep >= sweeps - k
    s = np.zeros((k, points))
    np.maximum.at(s, (events.sweep[recent] - (sweeps - k), events.bucket[recent]),
                  level_mw[recent])
    if rng is None:
        return s.mean(axis=0) + noise_mw
    z = (rng.standard_normal(s.shape) + 1j * rng.standard_normal(s.shape)) / math.sqrt(2.0)
    x = np.abs(np.sqrt(s) + math.sqrt(noise_mw) * z) ** 2
    return dbm_to_mw(np.mean(mw_to_dbm(np.maximum(x, 1e-300)), axis=0))
