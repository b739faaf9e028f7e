"""Faults: a silent analyzer, malformed traces, rejected settings, out-of-range power."""

from __future__ import annotations

import math
import time

import pytest

from raptar_twin.backends.pxa.driver import PxaAnalyzer
from raptar_twin.backends.pxa.injected_faults import TRACE_FAULTS
from raptar_twin.backends.pxa.scpi import AnalyzerSettings
from raptar_twin.errors import InstrumentError
from raptar_twin.rf.validity import check_power

from .conftest import probe_on_boresight

FAULT_TIMEOUT_S = 0.5
# Scheduling slack on a loaded 2-core CI box; the contract is "within the configured timeout".
TIMEOUT_SLACK_S = 1.0
# A 5 cm boresight scan point's link-budget bounds (a scenario would state these).
LOWER_DBM, UPPER_DBM = -45.0, -10.0


def test_silent_analyzer_gives_instrument_error_within_the_timeout(bench_quiet):
    b = bench_quiet
    with PxaAnalyzer(b.server.resource_string, timeout_s=FAULT_TIMEOUT_S) as pxa:
        pxa.configure(AnalyzerSettings())
        b.emulator.stop_answering()
        t0 = time.monotonic()
        with pytest.raises(InstrumentError, match="did not answer"):
            pxa.acquire(1.0, b.clock)
        elapsed_s = time.monotonic() - t0
        assert FAULT_TIMEOUT_S * 0.8 <= elapsed_s <= FAULT_TIMEOUT_S + TIMEOUT_SLACK_S
        # the link is out of step now: no late answer can be mistaken for the next one
        b.emulator.resume_answering()
        with pytest.raises(InstrumentError, match="reopen"):
            pxa.identify()


def test_unreachable_analyzer_is_an_instrument_error():
    # pyvisa-py connects lazily: the refusal surfaces at the first exchange, still as InstrumentError
    with pytest.raises(InstrumentError, match="cannot open|refused"):
        PxaAnalyzer("TCPIP0::127.0.0.1::1::SOCKET", timeout_s=FAULT_TIMEOUT_S).identify()
    with pytest.raises(InstrumentError, match="cannot open"):
        PxaAnalyzer("not a resource", timeout_s=FAULT_TIMEOUT_S)


@pytest.mark.parametrize("fmt", ["ASC", "REAL,32"])
@pytest.mark.parametrize("fault", TRACE_FAULTS)
def test_malformed_trace_gives_instrument_error_never_a_number(bench_quiet, fault, fmt):
    b = bench_quiet
    with PxaAnalyzer(b.server.resource_string, timeout_s=FAULT_TIMEOUT_S) as pxa:
        pxa.configure(AnalyzerSettings(data_format=fmt))
        b.emulator.inject_trace_fault(fault)
        with pytest.raises(InstrumentError, match="malformed|did not answer"):
            pxa.acquire(1.0, b.clock)


def test_rejected_configuration_lists_the_instrument_errors(bench_quiet):
    """60.5 GHz is beyond the PXA's own RF input: the instrument clips it and says so."""
    b = bench_quiet
    with pytest.raises(InstrumentError, match=r'rejected the configuration: -222,"Data out of range"'):
        b.pxa.configure(AnalyzerSettings(input_port="RF"))


def test_out_of_range_power_is_flagged_invalid(bench_quiet):
    b = bench_quiet
    b.pxa.configure(AnalyzerSettings())
    good = b.pxa.acquire(1.0, b.clock)
    assert check_power(good.power_dbm, LOWER_DBM, UPPER_DBM) == (True, None)
    b.poses.set_poses(*probe_on_boresight(0.05, roll_rad=math.pi / 2))  # bracket mounted 90 deg off
    bad = b.pxa.acquire(1.0, b.clock)
    valid, reason = check_power(bad.power_dbm, LOWER_DBM, UPPER_DBM)
    assert not valid and "below" in reason
