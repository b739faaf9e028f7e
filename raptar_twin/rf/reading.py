"""What the analyzer is expected to read for a tone: the mean and spread of a MAX-HOLD reading.

A MAX HOLD of N sweeps of a tone in receiver noise reads high by a bias that grows with N and
falls with the SNR (``rf.noise``); a prediction of a measured power has to include it, or every
residual carries it. The reading's distribution is that of ``F^{-1}(U^{1/N})`` (the maximum of N
draws), so its mean and standard deviation in dB are integrals over U in (0, 1), evaluated here
by Gauss-Legendre quadrature (deterministic, no Monte Carlo). Analyzer jitter and DUT drift are
added on top in dB (independent, zero mean), which is how the virtual PXA composes them.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from raptar_twin.rf.noise import dbm_to_mw, mw_to_dbm, tone_plus_noise_isf

_NODES, _WEIGHTS = np.polynomial.legendre.leggauss(48)
_U = 0.5 * (_NODES + 1.0)  # quadrature nodes on (0, 1)
_W = 0.5 * _WEIGHTS


@dataclass(frozen=True)
class ReadingModel:
    """The receiver's statistics for one acquisition setting."""

    noise_mw: float  # mean noise power in one RBW
    sweeps: int  # MAX-HOLD sweeps per reading
    jitter_sigma_db: float  # analyzer amplitude repeatability, 1 sigma
    drift_sigma_db: float  # DUT output drift, 1 sigma

    def hold_stats_db(self, tone_dbm) -> tuple[np.ndarray, np.ndarray]:
        """(mean, standard deviation) in dB of the MAX-HOLD reading of a tone of ``tone_dbm``."""
        tone = np.atleast_1d(np.asarray(tone_dbm, dtype=float))
        s = dbm_to_mw(tone)
        # Survival probability of the maximum at each node: 1 - u^(1/N).
        q = -np.expm1(np.log(_U) / max(1, self.sweeps))
        q = np.clip(q, np.finfo(float).tiny, 1.0 - np.finfo(float).eps)
        x = tone_plus_noise_isf(np.broadcast_to(q, (len(s), len(q))),
                                np.broadcast_to(s[:, None], (len(s), len(q))), self.noise_mw)
        x_db = mw_to_dbm(np.maximum(x, 1e-300))
        mean = x_db @ _W
        var = np.maximum((x_db - mean[:, None]) ** 2 @ _W, 0.0)
        return mean, np.sqrt(var)

    def expected_dbm(self, tone_dbm) -> np.ndarray:
        """Mean reading (dBm) of a tone: the tone plus the MAX-HOLD bias."""
        return self.hold_stats_db(tone_dbm)[0]

    def sigma_db(self, tone_dbm) -> np.ndarray:
        """1-sigma spread of one reading about its mean: hold statistics, jitter and drift."""
        hold_sd = self.hold_stats_db(tone_dbm)[1]
        return np.sqrt(hold_sd ** 2 + self.jitter_sigma_db ** 2 + self.drift_sigma_db ** 2)


def noise_mw_in_rbw(danl_dbm_per_hz: float, rbw_hz: float) -> float:
    return float(dbm_to_mw(danl_dbm_per_hz + 10.0 * math.log10(rbw_hz)))
