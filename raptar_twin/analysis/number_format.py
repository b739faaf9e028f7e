"""How the report prints numbers: dB, correlations, angles and frequencies (report.md, the
figures' titles, and the tests that read them back)."""

from __future__ import annotations

import math

def fmt_db(value: float | None) -> str:
    """dB / dBm values: two decimals, 'n/a' when undefined."""
    return "n/a" if value is None or not math.isfinite(value) else f"{value:.2f}"


def fmt_rho(value: float | None) -> str:
    """Correlation: three decimals (paper style 0.988)."""
    return "n/a" if value is None or not math.isfinite(value) else f"{value:.3f}"


def fmt_num(value: float | None, digits: int = 1) -> str:
    """Fixed decimals, never "-0.0" (a value a hair below zero shows as zero)."""
    if value is None or not math.isfinite(value):
        return "n/a"
    return f"{round(value, digits) + 0.0:.{digits}f}"


def fmt_deg(value: float | None) -> str:
    """Angles: one decimal (a peak a hair off boresight is at 0.0 deg)."""
    return fmt_num(value)


def fmt_hz(value: float) -> str:
    """A frequency in the largest unit that keeps it at 1 or more (60.5 GHz, 20 MHz, 1 kHz)."""
    for unit, scale in (("GHz", 1e9), ("MHz", 1e6), ("kHz", 1e3)):
        if abs(value) >= scale:
            return f"{value / scale:g} {unit}"
    return f"{value:g} Hz"
