"""The convergence-based dwell: the real driver over pyvisa-py and a TCP socket against the
virtual PXA, whose trace is controlled through the probe pose it sees. A probe holding still
gives a flat MAX-HOLD trace (the dwell ends at dwell_min_s); a probe creeping toward the DUT
gives a rising one (the dwell runs to dwell_max_s)."""

from __future__ import annotations

import numpy as np
import pytest

from raptar_twin.backends.protocols import ConvergedDwell
from raptar_twin.backends.pxa.scpi import AnalyzerSettings

from .conftest import probe_on_boresight

RULE = ConvergedDwell(min_s=1.0, max_s=4.0, tolerance_db=0.05, stable_reads=3, poll_s=0.25)
APPROACH_M_PER_S = 0.002  # 2 mm/s at 5 cm: about +0.35 dB/s, far above the tolerance per read


class ApproachingProbe:
    """The probe moves toward the DUT along boresight as the twin clock advances."""

    def __init__(self, clock, start_radius_m: float = 0.05) -> None:
        self.clock, self.start_radius_m = clock, start_radius_m
        self.t0_s = clock.now_s()

    def true_poses(self):
        r = self.start_radius_m - APPROACH_M_PER_S * (self.clock.now_s() - self.t0_s)
        return probe_on_boresight(r)


def _sent(pxa) -> list[str]:
    sent: list[str] = []
    pxa.observer = lambda command, response: sent.append(command)
    return sent


def test_flat_trace_stops_at_dwell_min(bench_noisy):
    b = bench_noisy
    b.pxa.configure(AnalyzerSettings())
    sent = _sent(b.pxa)
    t0 = b.clock.now_s()
    a = b.pxa.acquire_converged(RULE, b.clock)
    assert a.dwell_s == pytest.approx(RULE.min_s)
    assert b.clock.now_s() - t0 == pytest.approx(RULE.min_s)  # lab time: the dwell, nothing more
    assert len(a.increments_db) == RULE.stable_reads
    assert all(0.0 <= d < RULE.tolerance_db for d in a.increments_db)
    expected = b.model.received_power_dbm(*b.poses.true_poses(), None)
    assert a.power_dbm == pytest.approx(expected, abs=0.5)
    # trigger once, read the trace every poll (1 s / 0.25 s = 4 reads), then stop the sweeps
    assert sent.count(":INIT:IMM") == 1 and sent.count(":TRAC:DATA? TRACE1") == 4
    assert sent[-1] == ":ABOR" and "*OPC?" not in sent
    assert b.pxa.pop_errors() == []


def test_rising_trace_waits_to_dwell_max(bench_noisy):
    b = bench_noisy
    b.emulator.pose_source = ApproachingProbe(b.clock)
    b.pxa.configure(AnalyzerSettings())
    t0 = b.clock.now_s()
    a = b.pxa.acquire_converged(RULE, b.clock)
    assert a.dwell_s == pytest.approx(RULE.max_s)
    assert b.clock.now_s() - t0 == pytest.approx(RULE.max_s)
    assert all(d > RULE.tolerance_db for d in a.increments_db)
    # the held level is the closest approach's: the hold kept what the probe saw last
    closest = b.model.received_power_dbm(*probe_on_boresight(0.05 - APPROACH_M_PER_S * RULE.max_s),
                                         None)
    assert a.power_dbm == pytest.approx(closest, abs=0.5)


def test_a_marker_reading_and_a_stopped_sequence_leave_the_next_acquisition_clean(bench_noisy):
    b = bench_noisy
    b.pxa.configure(AnalyzerSettings(power_from="marker", data_format="REAL,32"))
    first = b.pxa.acquire_converged(RULE, b.clock)
    fixed = b.pxa.acquire(1.0, b.clock)  # after :ABOR a fixed dwell works as before
    assert first.dwell_s == pytest.approx(RULE.min_s) and fixed.dwell_s == 1.0
    assert abs(first.power_dbm - fixed.power_dbm) < 0.5
    assert b.pxa.pop_errors() == []


def test_the_rule_is_validated_and_needs_k_flat_reads():
    with pytest.raises(ValueError, match="max_s"):
        ConvergedDwell(min_s=2.0, max_s=1.0)
    with pytest.raises(ValueError, match="stable_reads"):
        ConvergedDwell(stable_reads=0)
    with pytest.raises(ValueError, match="poll_s"):
        ConvergedDwell(poll_s=float("nan"))
    rule = ConvergedDwell(tolerance_db=0.05, stable_reads=3)
    assert not rule.converged([0.0, 0.0])  # fewer than k reads
    assert rule.converged([0.3, 0.0, 0.01, 0.04])
    assert not rule.converged([0.0, 0.0, 0.06, 0.0])
    assert not rule.converged(np.array([0.0, 0.05, 0.0]))  # the tolerance itself is growth
