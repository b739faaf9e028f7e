"""The one root-mean-square the studies use for residuals and prediction misses."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np


def rms(values: Sequence[float] | np.ndarray) -> float:
    """Root mean square of ``values`` (a float, not a NumPy scalar)."""
    return float(np.sqrt(np.mean(np.square(values))))
