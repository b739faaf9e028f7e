"""Noise floor, exact MAX/MIN-HOLD sampling against brute-force sweeps, the quantile it samples
with, OU drift."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.special import gammainc
from scipy.stats import ncx2

from raptar_twin.rf.noise import (
    NEWTON_MIN_Q,
    OuDrift,
    _ncx2_df2_isf,
    held_trace_mw,
    noise_floor_dbm,
)

SAMPLES = 4000
# The trace synthesis' own quantile against scipy's (which searches the CDF by bracketing).
QUANTILE_REL_TOL = 1e-10


def brute_force(signal_mw: float, noise_mw: float, sweeps: int, reduce, rng) -> np.ndarray:
    z = (rng.standard_normal((sweeps, SAMPLES)) + 1j * rng.standard_normal((sweeps, SAMPLES))) / math.sqrt(2)
    return reduce(np.abs(math.sqrt(signal_mw) + math.sqrt(noise_mw) * z) ** 2, axis=0)


def quantiles_db(x: np.ndarray) -> np.ndarray:
    return 10 * np.log10(np.quantile(x, [0.1, 0.5, 0.9]))


def test_noise_floor_from_danl_and_rbw():
    assert noise_floor_dbm(-130.0, 1e6) == pytest.approx(-70.0)
    assert noise_floor_dbm(-150.0, 10e3) == pytest.approx(-110.0)


@pytest.mark.parametrize("snr_db,sweeps,tol_db", [
    (None, 1, 0.15),     # pure noise, one sweep: exponential power
    (None, 300, 0.1),    # noise-only bins under MAX HOLD
    (7.0, 300, 0.1),     # tone near the floor: non-central chi-square branch
    (43.0, 300, 0.01),   # strong tone: Gaussian-limit branch, the MAX-HOLD positive bias
])
def test_max_hold_matches_brute_force_sweeps(snr_db, sweeps, tol_db):
    s = 0.0 if snr_db is None else 10 ** (snr_db / 10)
    exact = held_trace_mw(np.full(SAMPLES, s), 1.0, sweeps, "MAXH", np.random.default_rng(1))
    brute = brute_force(s, 1.0, sweeps, np.max, np.random.default_rng(2))
    np.testing.assert_allclose(quantiles_db(exact), quantiles_db(brute), atol=tol_db)


def test_min_hold_matches_brute_force_sweeps():
    exact = held_trace_mw(np.full(SAMPLES, 10.0), 1.0, 50, "MINH", np.random.default_rng(3))
    brute = brute_force(10.0, 1.0, 50, np.min, np.random.default_rng(4))
    np.testing.assert_allclose(quantiles_db(exact), quantiles_db(brute), atol=0.1)


def test_max_hold_bias_at_40_db_snr_over_10000_sweeps():
    """The held tone reads high: (1 + sqrt(2 / SNR) * g_max)^2 with g_max ~ 3.8 -> ~ +0.23 dB."""
    s = 1e4
    held = held_trace_mw(np.full(SAMPLES, s), 1.0, 10000, "MAXH", np.random.default_rng(5))
    bias_db = 10 * np.log10(np.median(held) / s)
    g = 3.8  # median of the max of 1e4 standard normals
    assert bias_db == pytest.approx(20 * math.log10(1 + g / math.sqrt(2 * s)), abs=0.02)


def test_noise_free_trace_is_the_mean_power_and_write_average_types():
    s = np.array([0.0, 1.0, 100.0])
    np.testing.assert_array_equal(held_trace_mw(s, 0.5, 1000, "MAXH", None), s + 0.5)
    rng = np.random.default_rng(6)
    write = held_trace_mw(np.full(SAMPLES, 100.0), 1.0, 5, "WRIT", rng)
    aver = held_trace_mw(np.full(SAMPLES, 100.0), 1.0, 32, "AVER", rng)
    assert np.std(10 * np.log10(aver)) < np.std(10 * np.log10(write)) / 3  # averaging smooths
    with pytest.raises(ValueError, match="trace_type"):
        held_trace_mw(s, 1.0, 1, "PEAK", rng)
    with pytest.raises(ValueError, match="sweeps"):
        held_trace_mw(s, 1.0, 0, "MAXH", rng)


def test_same_seed_same_trace():
    s = np.linspace(0.0, 50.0, 101)
    a = held_trace_mw(s, 1.0, 77, "MAXH", np.random.default_rng(9))
    b = held_trace_mw(s, 1.0, 77, "MAXH", np.random.default_rng(9))
    np.testing.assert_array_equal(a, b)


def test_ou_drift_has_the_configured_sigma_and_ou_correlation():
    sigma, tau = 0.2, 100.0
    t = np.arange(0.0, 2000 * tau, tau / 10)
    stds, rhos = [], []
    for seed in range(8):
        drift = OuDrift(sigma, tau, np.random.default_rng(seed))
        x = np.array([drift.offset_db(v) for v in t])
        stds.append(np.std(x))
        rhos.append(np.corrcoef(x[:-10], x[10:])[0, 1])  # lag = one tau
    assert np.mean(stds) == pytest.approx(sigma, rel=0.05)
    assert np.mean(rhos) == pytest.approx(math.exp(-1.0), abs=0.03)


def test_ou_drift_is_a_pure_function_of_lab_time():
    """Resume-safe: the same seed gives the same drift at a time, whatever was asked before."""
    a = OuDrift(0.1, 600.0, np.random.default_rng(3))
    b = OuDrift(0.1, 600.0, np.random.default_rng(3))
    forward = [a.offset_db(t) for t in (0.0, 50.0, 3000.0)]
    assert [b.offset_db(t) for t in (3000.0, 0.0, 50.0)] == [forward[2], forward[0], forward[1]]
    assert forward[0] != forward[2]
    assert OuDrift(0.0, 600.0, np.random.default_rng(0)).offset_db(3.0) == 0.0


def _log_uniform(rng, lo: float, hi: float, n: int) -> np.ndarray:
    return np.exp(rng.uniform(math.log(lo), math.log(hi), n))


@pytest.mark.parametrize("q_lo,q_hi,rtol", [
    (1e-12, NEWTON_MIN_Q, QUANTILE_REL_TOL),  # handed to scipy's isf
    # 1 - F is resolved to ~1e-16 absolute: the quantile to ~2e-17 / q relative.
    (NEWTON_MIN_Q, 1e-6, 4e-17 / NEWTON_MIN_Q),
    (1e-6, 1e-3, QUANTILE_REL_TOL),           # the MAX-HOLD upper tail
    (1e-3, 0.5, QUANTILE_REL_TOL),
])
def test_upper_quantile_by_newton_equals_scipys_isf(q_lo, q_hi, rtol):
    rng = np.random.default_rng(3)
    q = _log_uniform(rng, q_lo, q_hi, 20_000)
    nc = 10.0 ** rng.uniform(-12.0, 3.0, q.size)  # the range the synthesis hands it
    got = _ncx2_df2_isf(q, nc)
    np.testing.assert_allclose(got, ncx2.isf(q, 2, nc), rtol=rtol, atol=0.0)


def test_lower_quantile_by_newton_inverts_the_poisson_mixture_cdf():
    """In the lower half scipy's isf is itself off by up to 1e-7 (near F = 1e-9), so the
    reference is the CDF as a Poisson mixture of central chi-square CDFs, summed directly."""
    rng = np.random.default_rng(4)
    p = _log_uniform(rng, 1e-9, 0.5, 400)  # P(X <= x)
    nc = 10.0 ** rng.uniform(-12.0, 3.0, p.size)
    x = _ncx2_df2_isf(1.0 - p, nc)
    j = np.arange(2000)
    log_w = (-0.5 * nc[:, None] + j * np.log(0.5 * nc[:, None])
             - np.cumsum(np.log(np.maximum(j, 1)))[None, :])
    cdf = np.sum(np.exp(log_w) * gammainc(j + 1, 0.5 * x[:, None]), axis=1)
    np.testing.assert_allclose(cdf, 1.0 - (1.0 - p), rtol=QUANTILE_REL_TOL, atol=0.0)
