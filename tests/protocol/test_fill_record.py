"""The lab-day fill recorder through the real driver over TCP, on the virtual PXA: its curve
is the independent Monte-Carlo's of test_fmcw_fill (the same instrument definitions)."""

from __future__ import annotations

import numpy as np

from raptar_twin.backends.clock import SimClock
from raptar_twin.backends.pxa.driver import PxaAnalyzer
from raptar_twin.backends.pxa.emulator import StaticPoseSource, VirtualPXA
from raptar_twin.backends.pxa.scpi import AnalyzerSettings
from raptar_twin.backends.pxa.server import serve_analyzer
from raptar_twin.rf import RfConfig, build_rf_model
from raptar_twin.studies.fill_record import record_fill

from .conftest import probe_on_boresight
from .test_fmcw_fill import (
    CENTER_HZ,
    POINTS,
    RBW_HZ,
    SPAN_HZ,
    SWEEP_S,
    SWEEPS,
    VBW_HZ,
    monte_carlo_fill,
    radar,
)


def test_the_recorded_fill_is_the_monte_carlos():
    emission = radar("100%")
    settings = AnalyzerSettings(center_hz=CENTER_HZ, span_hz=SPAN_HZ, rbw_hz=RBW_HZ,
                                vbw_hz=VBW_HZ, sweep_points=POINTS)
    band = (CENTER_HZ - SPAN_HZ / 2, CENTER_HZ + SPAN_HZ / 2)
    # a read just after each of the first sweeps, then one long after (the converged trace)
    read_times = tuple((n + 0.5) * SWEEP_S for n in range(1, SWEEPS + 1)) + (3000 * SWEEP_S,)
    curves, level = [], None
    for seed in range(8):
        model = build_rf_model(RfConfig())
        clock = SimClock()
        emulator = VirtualPXA(model, StaticPoseSource(*probe_on_boresight(0.05)), clock,
                              np.random.default_rng(seed), noise=False, emission=emission)
        server = serve_analyzer(emulator)
        pxa = PxaAnalyzer(server.resource_string, timeout_s=10.0)
        try:
            record = record_fill(pxa, settings, band, clock, read_times)
        finally:
            pxa.close()
            server.close()
        assert record.sweep_time_s == SWEEP_S and record.sweeps[0] == 1
        assert record.fill_fraction[-1] == 1.0
        assert all(b >= a for a, b in zip(record.fill_fraction, record.fill_fraction[1:]))
        curves.append(record.fill_fraction[:SWEEPS])
        level = 10 ** (model.received_power_dbm(*probe_on_boresight(0.05), None) / 10)
    mc = monte_carlo_fill(emission, level, np.random.default_rng(5).uniform(
        0.0, emission.frame_period_s, 100))
    assert np.max(np.abs(np.mean(curves, axis=0) - mc)) < 0.05
