"""Range check of a measured power against the scenario's link-budget bounds, and optionally
against the analyzer's noise floor (a reading at the floor is no signal, whatever its level)."""

from __future__ import annotations

import math
from typing import NamedTuple


class PowerCheck(NamedTuple):
    valid: bool
    reason: str | None


def check_power(power_dbm: float, lower_dbm: float, upper_dbm: float, *,
                noise_floor_dbm: float | None = None, min_snr_db: float | None = None) -> PowerCheck:
    """Valid iff ``lower_dbm <= power_dbm <= upper_dbm``, finite and, when both ``min_snr_db``
    and ``noise_floor_dbm`` are given, at least ``min_snr_db`` above the floor; ``reason`` says
    why not."""
    if not lower_dbm < upper_dbm:
        raise ValueError(f"lower_dbm ({lower_dbm}) must be below upper_dbm ({upper_dbm})")
    try:
        p = float(power_dbm)
    except (TypeError, ValueError):
        return PowerCheck(False, f"power {power_dbm!r} is not a number")
    if not math.isfinite(p):
        return PowerCheck(False, f"power {p} dBm is not finite")
    if p < lower_dbm:
        return PowerCheck(False, f"power {p:.2f} dBm below the link-budget lower bound {lower_dbm:.2f} dBm")
    if p > upper_dbm:
        return PowerCheck(False, f"power {p:.2f} dBm above the link-budget upper bound {upper_dbm:.2f} dBm")
    if min_snr_db is not None and noise_floor_dbm is not None \
            and p - noise_floor_dbm < min_snr_db:
        return PowerCheck(False, f"power {p:.2f} dBm only {p - noise_floor_dbm:.1f} dB above the "
                          f"noise floor {noise_floor_dbm:.2f} dBm (min_snr_db {min_snr_db:g}): "
                          "no signal")
    return PowerCheck(True, None)
