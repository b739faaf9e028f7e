"""The analyzer-side faults the twin injects, and the driver's recovery from each: a stalled
reply, one garbled trace, a DUT that stops transmitting for a while."""

from __future__ import annotations

import math
import time

import pytest

from raptar_twin.backends.pxa.driver import PxaAnalyzer
from raptar_twin.backends.pxa.scpi import AnalyzerSettings
from raptar_twin.errors import InstrumentError
from raptar_twin.rf.validity import check_power

STALL_S = 1.0
# Long enough that an unstalled loopback reply, even on a loaded CI box, is clearly shorter.
SHORT_STALL_S = 1.5
TIMEOUT_S = 0.4
DWELL_S = 1.0
NO_SIGNAL_SNR_DB = 6.0


def _acquire(pxa, bench):
    return pxa.acquire(DWELL_S, bench.clock)


def test_a_stall_beyond_the_timeout_is_recovered_by_a_new_connection(bench_quiet):
    b = bench_quiet
    with PxaAnalyzer(b.server.resource_string, timeout_s=TIMEOUT_S) as pxa:
        pxa.configure(AnalyzerSettings())
        clean = _acquire(pxa, b).power_dbm
        b.server.stall_next_reply(STALL_S)
        with pytest.raises(InstrumentError, match="did not answer"):
            _acquire(pxa, b)
        with pytest.raises(InstrumentError, match="reopen"):  # out of step until recovered
            pxa.identify()
        pxa.recover()
        time.sleep(STALL_S)  # the late reply lands on the old connection, not on this one
        assert _acquire(pxa, b).power_dbm == pytest.approx(clean, abs=0.01)
        assert pxa.read_settings() == AnalyzerSettings()


def test_a_stall_shorter_than_the_timeout_only_delays(bench_quiet):
    b = bench_quiet
    with PxaAnalyzer(b.server.resource_string, timeout_s=4.0) as pxa:
        pxa.configure(AnalyzerSettings())
        b.server.stall_next_reply(SHORT_STALL_S)
        t0 = time.monotonic()
        assert pxa.identify().startswith("Keysight")
        assert time.monotonic() - t0 >= SHORT_STALL_S
        t0 = time.monotonic()
        pxa.identify()  # one reply only: the next one is not held back
        assert time.monotonic() - t0 < SHORT_STALL_S


def test_one_garbled_trace_then_clean_again(bench_quiet):
    b = bench_quiet
    b.emulator.inject_trace_fault("garbage", count=1)
    with PxaAnalyzer(b.server.resource_string, timeout_s=1.0) as pxa:
        pxa.configure(AnalyzerSettings())
        with pytest.raises(InstrumentError, match="malformed"):
            _acquire(pxa, b)
        pxa.recover()
        assert math.isfinite(_acquire(pxa, b).power_dbm)


def test_a_silent_dut_reads_as_no_signal_and_comes_back(bench_quiet):
    b = bench_quiet
    b.pxa.configure(AnalyzerSettings())
    on = _acquire(b.pxa, b)
    b.emulator.silence_dut(3 * DWELL_S)
    off = _acquire(b.pxa, b)
    assert off.power_dbm < on.power_dbm - 20.0
    valid, reason = check_power(off.power_dbm, -90.0, -10.0, noise_floor_dbm=off.noise_floor_dbm,
                                min_snr_db=NO_SIGNAL_SNR_DB)
    assert not valid and "no signal" in reason
    # the link-budget bounds alone take the floor for a reading
    assert check_power(off.power_dbm, -90.0, -10.0).valid
    b.clock.sleep(3 * DWELL_S)
    back = _acquire(b.pxa, b)
    assert back.power_dbm == pytest.approx(on.power_dbm, abs=0.01)
    assert check_power(back.power_dbm, -90.0, -10.0, noise_floor_dbm=back.noise_floor_dbm,
                       min_snr_db=NO_SIGNAL_SNR_DB).valid
