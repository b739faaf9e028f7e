"""Range check of a measured power against the scenario's link-budget bounds."""

from __future__ import annotations

import math
from typing import NamedTuple


class PowerCheck(NamedTuple):
    valid: bool
    reason: str | None


def check_power(power_dbm: float, lower_dbm: float, upper_dbm: float) -> PowerCheck:
    """Valid iff ``lower_dbm <= power_dbm <= upper_dbm`` and finite; ``reason`` says why not."""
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
    return PowerCheck(True, None)
