"""Receiver noise, MAX-HOLD statistics and DUT drift; every draw from an injected Generator.

Per sweep, each trace point shows the power of the (RBW-filtered) tone plus complex Gaussian
receiver noise: ``X = |sqrt(s) + sqrt(n) z|^2`` with ``z ~ CN(0, 1)``, so ``X / (n/2)`` is
non-central chi-square with 2 degrees of freedom and non-centrality ``2 s / n``. A MAX HOLD over
N sweeps is the maximum of N such draws; it is sampled exactly by inverse transform
(``F^{-1}(U^{1/N})``), so a 20 s hold of thousands of sweeps costs one draw per point. This keeps
the real positive bias of MAX HOLD on a tone in noise (+0.3 dB at 40 dB SNR for 10^4 sweeps).
"""

from __future__ import annotations

import math

import numpy as np
from scipy.special import chndtr, i0e, ndtri
from scipy.stats import ncx2

# Above this non-centrality the tone dominates: use the Gaussian limit of the in-phase noise
# (the quadrature part contributes its mean n/2); relative error < 1e-4 in power.
GAUSSIAN_LIMIT_NC = 1000.0
# AVERAGE trace type: simulate at most this many sweeps (the average converges long before).
AVERAGE_SIM_SWEEPS_MAX = 32
# The 2-degree non-central chi-square quantile (``_ncx2_df2_isf``): Newton steps on the log of
# the tail being matched, at most this many (two to four are typical; the rest go to scipy's own
# isf). The upper tail 1 - F is resolved to ~1e-16 absolute, so the quantile to about
# 2e-17 / q relative (2e-9 at q = 1e-8); below ``NEWTON_MIN_Q`` (a bin in thirty traces of a
# 10^4-sweep MAX HOLD) scipy's isf takes over.
NEWTON_MAX_STEPS = 8
NEWTON_MIN_Q = 1e-8
TRACE_TYPES = ("WRIT", "MAXH", "MINH", "AVER")


def noise_floor_dbm(danl_dbm_per_hz: float, rbw_hz: float) -> float:
    """Mean noise power in one resolution bandwidth."""
    return danl_dbm_per_hz + 10.0 * math.log10(rbw_hz)


def dbm_to_mw(p_dbm):
    return 10.0 ** (np.asarray(p_dbm, dtype=float) / 10.0)


def mw_to_dbm(p_mw):
    return 10.0 * np.log10(p_mw)


def tone_plus_noise_isf(q: np.ndarray, signal_mw: np.ndarray, noise_mw: float) -> np.ndarray:
    """Power x with P(X > x) = q for X = |sqrt(s) + sqrt(n) z|^2 (vectorized over points)."""
    q = np.asarray(q, dtype=float)
    s = np.broadcast_to(np.asarray(signal_mw, dtype=float), q.shape)
    nc = 2.0 * s / noise_mw
    out = np.empty_like(q)
    zero = nc < 1e-12
    out[zero] = -noise_mw * np.log(q[zero])
    mid = ~zero & (nc <= GAUSSIAN_LIMIT_NC)
    out[mid] = noise_mw / 2.0 * _ncx2_df2_isf(q[mid], nc[mid])
    big = nc > GAUSSIAN_LIMIT_NC
    g = -ndtri(q[big])  # norm.isf without the rv_continuous wrapper
    out[big] = (np.sqrt(s[big]) + math.sqrt(noise_mw / 2.0) * g) ** 2 + noise_mw / 2.0
    return np.maximum(out, 0.0)


def _ncx2_df2_isf(q: np.ndarray, nc: np.ndarray) -> np.ndarray:
    """``scipy.stats.ncx2.isf(q, 2, nc)`` to 1e-10 relative (upper tail below q = 1e-6: to
    ~2e-17 / q), two to three times faster.

    scipy's isf searches the CDF by bracketing; the quantile is instead found by Newton steps on
    log S(x) - log q (upper half) or log F(x) - log(1 - q) (lower half), each tail taken from
    ``chndtr`` where it is resolved, with the closed-form density of two degrees of freedom,
    f(x) = exp(-(sqrt(x) - sqrt(nc))^2 / 2) i0e(sqrt(nc x)) / 2. Both logs are concave (the
    density is log-concave for two or more degrees of freedom), so from the guess the steps
    close in monotonically after at most one overshoot."""
    x = np.empty_like(q)
    rest = q < NEWTON_MIN_Q
    upper = ~rest & (q <= 0.5)
    lower = q > 0.5
    for sel, is_upper in ((upper, True), (lower, False)):
        qs, ncs = q[sel], nc[sel]
        if is_upper:
            target = np.log(qs)
            guess = np.maximum(-2.0 * target, (np.sqrt(ncs) - ndtri(qs)) ** 2 + 1.0)
        else:
            p = 1.0 - qs
            target = np.log(p)
            guess = np.minimum(2.0 * p * np.exp(0.5 * np.minimum(ncs, 1400.0)),
                               np.maximum(np.sqrt(ncs) + ndtri(p), 0.0) ** 2 + 1.0)
        xs, done = _newton_quantile(guess, ncs, target, is_upper)
        x[sel] = xs
        rest[np.flatnonzero(sel)[~done]] = True
    if rest.any():
        x[rest] = ncx2.isf(q[rest], 2, nc[rest])
    return x


def _newton_quantile(x: np.ndarray, nc: np.ndarray, target: np.ndarray,
                     upper: bool) -> tuple[np.ndarray, np.ndarray]:
    """Newton on log(tail(x)) = target (see ``_ncx2_df2_isf``); (x, converged mask)."""
    x = x.copy()
    done = np.zeros(len(x), dtype=bool)
    active = np.arange(len(x))
    for _ in range(NEWTON_MAX_STEPS):
        xa, nca = x[active], nc[active]
        cdf = chndtr(xa, 2.0, nca)
        tail = 1.0 - cdf if upper else cdf
        root_x = np.sqrt(xa)
        f = 0.5 * np.exp(-0.5 * (root_x - np.sqrt(nca)) ** 2) * i0e(root_x * np.sqrt(nca))
        with np.errstate(divide="ignore", invalid="ignore"):
            step = (np.log(tail) - target[active]) * tail / f
        if not upper:
            step = -step
        ok = np.isfinite(step)
        # Converged: the step is below what the tail resolves (1 - F to ~1e-16 absolute, F to
        # ~1e-16 relative), or so small that this step's quadratic convergence leaves ~1e-14.
        conv = ok & (np.abs(step) <= 4e-16 * (1.0 if upper else tail) / f + 1e-7 * xa)
        # A step past zero (from far right in the lower tail) goes a quarter of the way instead.
        x[active] = np.where(ok, np.maximum(xa + step, 0.25 * xa), xa)
        done[active[conv]] = True
        active = active[ok & ~conv]
        if not active.size:
            break
    return x, done


#: Trace averaging scales of the X-series ``:AVER:TYPE``: log-power (video), power (RMS), voltage.
AVERAGE_TYPES = ("LOG", "RMS", "SCAL")


def average_sweeps_mw(sweeps_mw: np.ndarray, weights: np.ndarray, average_type: str) -> np.ndarray:
    """Weighted average over axis 0 of per-sweep powers on the ``average_type`` scale: the mean
    of dBm (LOG), of mW (RMS) or of sqrt(mW), squared (SCAL)."""
    x = np.maximum(np.asarray(sweeps_mw, dtype=float), 1e-300)
    w = np.asarray(weights, dtype=float).reshape((-1,) + (1,) * (x.ndim - 1))
    if average_type == "LOG":
        return dbm_to_mw(np.sum(w * mw_to_dbm(x), axis=0) / np.sum(w))
    if average_type == "RMS":
        return np.sum(w * x, axis=0) / np.sum(w)
    if average_type == "SCAL":
        return (np.sum(w * np.sqrt(x), axis=0) / np.sum(w)) ** 2
    raise ValueError(f"average_type must be one of {', '.join(AVERAGE_TYPES)}, got {average_type!r}")


def held_trace_mw(signal_mw: np.ndarray, noise_mw: float, sweeps: int, trace_type: str,
                  rng: np.random.Generator | None, average_type: str = "LOG") -> np.ndarray:
    """Trace after ``sweeps`` sweeps with trace type WRIT/MAXH/MINH/AVER (averaged on the
    ``average_type`` scale); rng None = mean values."""
    s = np.asarray(signal_mw, dtype=float)
    if trace_type not in TRACE_TYPES:
        raise ValueError(f"trace_type must be one of {', '.join(TRACE_TYPES)}, got {trace_type!r}")
    if sweeps < 1:
        raise ValueError(f"sweeps must be >= 1, got {sweeps}")
    if rng is None:
        return s + noise_mw
    if trace_type == "AVER":  # per-sweep envelopes averaged on the chosen scale
        k = min(sweeps, AVERAGE_SIM_SWEEPS_MAX)
        z = (rng.standard_normal((k,) + s.shape) + 1j * rng.standard_normal((k,) + s.shape)) / math.sqrt(2)
        x = np.abs(np.sqrt(s) + math.sqrt(noise_mw) * z) ** 2
        return average_sweeps_mw(x, np.ones(k), average_type)
    u = rng.random(s.shape)
    u = np.where(u > 0.0, u, np.finfo(float).tiny)
    if trace_type == "WRIT":
        q = u
    elif trace_type == "MAXH":
        q = -np.expm1(np.log(u) / sweeps)  # survival prob. of the max: 1 - U^(1/N)
    else:  # MINH
        q = np.exp(np.log(u) / sweeps)
    q = np.clip(q, np.finfo(float).tiny, 1.0 - np.finfo(float).eps)
    return tone_plus_noise_isf(q, s, noise_mw)


def single_reading_dbm(signal_dbm: float, noise_mw: float, jitter_sigma_db: float,
                       rng: np.random.Generator) -> float:
    """One noisy power reading: tone + one noise draw, then analyzer amplitude jitter."""
    x = held_trace_mw(np.array([dbm_to_mw(signal_dbm)]), noise_mw, 1, "WRIT", rng)[0]
    jitter_db = float(rng.normal(0.0, jitter_sigma_db)) if jitter_sigma_db > 0 else 0.0
    return float(mw_to_dbm(x)) + jitter_db


class OuDrift:
    """DUT output drift (dB): a stationary process with the Ornstein-Uhlenbeck covariance
    ``sigma^2 exp(-|dt| / tau)``, evaluable at any time in any order.

    Spectral construction: ``x(t) = sigma sqrt(2/K) sum_k cos(w_k t + p_k)`` with ``w_k`` drawn from
    the OU (Lorentzian = Cauchy, scale 1/tau) spectrum and uniform phases; E[cos(w dt)] is exactly
    exp(-|dt|/tau), the time-averaged variance is exactly sigma^2, and K = 256 makes it Gaussian
    to a good approximation. All randomness is drawn at construction, so the drift is a pure
    function of the lab time: a resumed run (same seed, clock restarted at the last lab time)
    sees the same drift as the uninterrupted one.
    """

    COMPONENTS = 256

    def __init__(self, sigma_db: float, tau_s: float, rng: np.random.Generator) -> None:
        if sigma_db < 0 or not tau_s > 0:
            raise ValueError("sigma_db must be >= 0 and tau_s > 0")
        self.sigma_db, self.tau_s = float(sigma_db), float(tau_s)
        self._omega = rng.standard_cauchy(self.COMPONENTS) / self.tau_s
        self._phase = rng.uniform(0.0, 2.0 * math.pi, self.COMPONENTS)
        self._scale = self.sigma_db * math.sqrt(2.0 / self.COMPONENTS)

    def offset_db(self, t_s: float) -> float:
        if self.sigma_db == 0.0:
            return 0.0
        return self._scale * float(np.sum(np.cos(self._omega * t_s + self._phase)))
