"""How the studies' tables print numbers: fixed digits, a missing value as ``-``, no ``-0.00``.

One home so the sweep, dwell and reproduce tables print the same value the same way.
"""

from __future__ import annotations

import math


def fixed(value: float | None, digits: int = 2) -> str:
    """``value`` with ``digits`` decimals; ``-`` for a missing or non-finite value.

    A value that rounds to zero from below prints as zero: ``-0.00`` reads as a sign that
    means something."""
    if value is None or (isinstance(value, float) and not math.isfinite(value)):
        return "-"
    text = f"{value:.{digits}f}"
    return text[1:] if text.startswith("-") and float(text) == 0.0 else text


def signed_difference(twin: float | None, paper: float | None, digits: int = 2) -> str:
    """``twin - paper`` with its sign (``+0.12``); ``-`` when either is missing."""
    if twin is None or paper is None:
        return "-"
    return f"{twin - paper:+.{digits}f}"


def with_spread(mean: float | None, spread: float | None, digits: int = 2) -> str:
    """``mean ± spread``; the mean alone when there is no spread."""
    if spread is None or mean is None:
        return fixed(mean, digits)
    return f"{fixed(mean, digits)} ± {fixed(spread, digits)}"



def mean_plus_minus_sd(mean: float | None, sd: float | None, digits: int) -> str:
    """``mean +- sd`` in ASCII, as the sweep and dwell tables print a Monte-Carlo statistic."""
    return f"{fixed(mean, digits)} +- {fixed(sd, digits)}"


def count_with_faults(count: int, failed: int) -> str:
    """A run count, and how many of them faulted when any did: ``12 (2 faulted)``."""
    return f"{count}" + (f" ({failed} faulted)" if failed else "")
