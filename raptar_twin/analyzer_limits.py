"""Limits of the Keysight X-Series PXA (N9030B / N9040B, swept SA mode) and its external mixers:
the facts the scenario validates an acquisition against and the driver and virtual PXA enforce.
Standard library only."""

from __future__ import annotations

CENTER_RANGE_HZ = (10.0, 1.1e12)  # external mixing reaches 1.1 THz
SPAN_RANGE_HZ = (10.0, 1.1e12)  # zero span is excluded: the acquisition needs a swept trace
RBW_RANGE_HZ = (1.0, 8e6)
VBW_RANGE_HZ = (1.0, 50e6)
SWEEP_POINTS_RANGE = (1, 100001)
REFERENCE_LEVEL_RANGE_DBM = (-170.0, 30.0)
HOLD_COUNT_RANGE = (1, 10000)  # "average/hold number"; averaging and MAX HOLD share it
DETECTORS = ("AVER", "EAV", "NEG", "NORM", "POS", "QPE", "RAV", "SAMP")
TRACE_TYPES = ("AVER", "MAXH", "MINH", "WRIT")
DATA_FORMATS = ("ASC", "REAL,32")
BYTE_ORDERS = ("NORM", "SWAP")  # NORM = big-endian (the X-series default)
INPUT_PORTS = ("EMIX", "RF")  # EMIX = external (harmonic) mixer input, option EXM
# Where the driver reads P_rx: the fetched trace (analyzed on the host) or marker 1 after a
# peak search on the instrument (what the lab's manual scripts read).
POWER_SOURCES = ("trace", "marker")
# Waveguide bands of Keysight's external mixers (Hz); the WR-15 M1971V covers V band.
MIXER_BANDS_HZ: dict[str, tuple[float, float]] = {
    "A": (26.5e9, 40e9),
    "Q": (33e9, 50e9),
    "U": (40e9, 60e9),
    "V": (50e9, 75e9),
    "E": (60e9, 90e9),
    "W": (75e9, 110e9),
    "F": (90e9, 140e9),
    "D": (110e9, 170e9),
    "G": (140e9, 220e9),
    "Y": (170e9, 260e9),
    "J": (220e9, 325e9),
}


# Auto-coupled sweep time of the swept SA: ST = K span / (RBW min(RBW, VBW)) (Gaussian RBW
# filters settle with K ~ 2-3), at least 1 us per trace point.
SWEEP_TIME_K = 2.0
MIN_SWEEP_TIME_PER_POINT_S = 1e-6


def auto_sweep_time_s(span_hz: float, rbw_hz: float, vbw_hz: float, points: int) -> float:
    """Auto-coupled sweep time (s) of one sweep."""
    return max(SWEEP_TIME_K * span_hz / (rbw_hz * min(rbw_hz, vbw_hz)),
               MIN_SWEEP_TIME_PER_POINT_S * points)


def lo_sweep_rate_hz_per_s(span_hz: float, points: int, sweep_time_s: float) -> float:
    """How fast the LO tunes: ``points`` buckets of span / (points - 1) in the sweep time."""
    bucket_hz = span_hz / (points - 1) if points > 1 else span_hz
    return points * bucket_hz / sweep_time_s
