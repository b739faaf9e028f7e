"""Channel power from a swept trace, as the analyzer's channel-power measurement computes it.

Each trace point is the power in one resolution bandwidth; a bucket is span / (points - 1)
wide, so the power density at a point is its power over the RBW filter's noise bandwidth. For
the Gaussian RBW filter (power response exp(-4 ln2 (f / RBW)^2)) that is
``ENBW = RBW sqrt(pi / (4 ln2)) = 1.0645 RBW``. The channel power over a band is the sum of the
points within it times bucket width / ENBW.

On a MAX-HOLD trace of an FMCW radar every bucket of the chirp's band holds the crossing's
peak (``swept_response``), so a filled chirp of power P over bandwidth W reads
``P G sigma_e / sigma W / ENBW``: a slow chirp W / ENBW times its power, the well-known
overestimate of a peak-held swept signal; a fast chirp less by its filter loss.
"""

from __future__ import annotations

import math

import numpy as np

from raptar_twin.backends.pxa.scpi import trace_frequencies_hz

GAUSSIAN_ENBW_PER_RBW = math.sqrt(math.pi / (4.0 * math.log(2.0)))


def channel_power_dbm(trace_dbm: np.ndarray, center_hz: float, span_hz: float, rbw_hz: float,
                      band_hz: tuple[float, float]) -> float:
    """The channel power (dBm) over ``band_hz`` of a trace taken with these settings."""
    trace = np.asarray(trace_dbm, dtype=float)
    if trace.size < 2:
        raise ValueError("channel power needs a trace of at least two points")
    freqs = trace_frequencies_hz(center_hz, span_hz, trace.size)
    inside = (freqs >= band_hz[0]) & (freqs <= band_hz[1])
    if not inside.any():
        raise ValueError(f"no trace point lies in {band_hz[0]:g}-{band_hz[1]:g} Hz")
    bucket_hz = span_hz / (trace.size - 1)
    total_mw = float(np.sum(10.0 ** (trace[inside] / 10.0))) * bucket_hz / (
        GAUSSIAN_ENBW_PER_RBW * rbw_hz)
    return 10.0 * math.log10(total_mw)
