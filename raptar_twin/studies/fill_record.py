"""How an FMCW DUT's MAX-HOLD trace fills on an analyzer, recorded through the driver.

The lab-day check of the twin's fill model: on the real PXA (or the virtual one) hold one
MAX-HOLD sequence, read the trace at fixed times, and count per read the fraction of the band's
buckets within ``within_db`` of what they hold at the end (the converged trace). The same
function on the twin gives the curve the real one is compared with (``tools/record_fmcw_fill.py``).
Plain SCPI through ``PxaAnalyzer``: the commands ``acquire_converged`` sends.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from raptar_twin.backends.protocols import Clock
from raptar_twin.backends.pxa.driver import PxaAnalyzer
from raptar_twin.backends.pxa.scpi import AnalyzerSettings, trace_frequencies_hz


@dataclass(frozen=True)
class FillRecord:
    """Per read: time from the trigger (s), sweeps completed, fraction of the band filled."""

    times_s: tuple[float, ...]
    sweeps: tuple[int, ...]
    fill_fraction: tuple[float, ...]
    sweep_time_s: float


def record_fill(pxa: PxaAnalyzer, settings: AnalyzerSettings, band_hz: tuple[float, float],
                clock: Clock, read_times_s: tuple[float, ...], within_db: float = 0.5) -> FillRecord:
    """Hold one MAX-HOLD sequence long enough for the last read time and read it at each."""
    pxa.configure(settings)
    count = pxa.hold_count_for(max(read_times_s))
    pxa.hold_count = count
    pxa.write(":TRAC:CLE TRACE1")
    pxa.write(":INIT:IMM")
    errors = pxa.pop_errors()  # the trigger was accepted before the clock starts
    if errors:
        raise ValueError(f"the analyzer rejected the trigger: {'; '.join(errors)}")
    start_s = clock.now_s()
    traces = []
    for t in read_times_s:
        clock.sleep(max(0.0, start_s + t - clock.now_s()))
        traces.append(np.asarray(pxa.fetch_trace(), dtype=float))
    pxa.write(":ABOR")
    freqs = trace_frequencies_hz(settings.center_hz, settings.span_hz, settings.sweep_points)
    inside = (freqs >= band_hz[0]) & (freqs <= band_hz[1])
    final = traces[-1][inside]
    sweep_s = float(pxa.sweep_time_s)
    fill = tuple(float(np.mean(tr[inside] >= final - within_db)) for tr in traces)
    sweeps = tuple(int(math.floor(t / sweep_s + 1e-9)) for t in read_times_s)
    return FillRecord(tuple(read_times_s), sweeps, fill, sweep_s)
