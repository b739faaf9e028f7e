"""Clocks: simulated time for twin runs, the monotonic wall clock for hardware runs.

Both satisfy :class:`raptar_twin.backends.protocols.Clock`. Times are seconds since the clock was
created, so a twin run and a lab run share one timeline convention (the journal records them).
"""

from __future__ import annotations

import math
import threading
import time


def _check_duration(duration_s: float) -> float:
    d = float(duration_s)
    if not math.isfinite(d) or d < 0.0:
        raise ValueError(f"duration_s must be a finite number >= 0, got {duration_s!r}")
    return d


class SimClock:
    """Virtual time: ``sleep`` advances the clock instantly; starts at 0.0 s.

    Thread-safe because the virtual PXA (server thread) and the scan controller (main thread) both
    advance it: the instrument "takes time" for sweeps while the controller dwells.
    """

    def __init__(self, start_s: float = 0.0) -> None:
        self._now_s = float(start_s)
        self._lock = threading.Lock()

    def now_s(self) -> float:
        with self._lock:
            return self._now_s

    def sleep(self, duration_s: float) -> None:
        d = _check_duration(duration_s)
        with self._lock:
            self._now_s += d

    def __repr__(self) -> str:
        return f"SimClock(now_s={self.now_s():.6f})"


class WallClock:
    """Real time (monotonic, immune to wall-time adjustments), seconds since construction."""

    def __init__(self) -> None:
        self._t0 = time.monotonic()

    def now_s(self) -> float:
        return time.monotonic() - self._t0

    def sleep(self, duration_s: float) -> None:
        time.sleep(_check_duration(duration_s))
