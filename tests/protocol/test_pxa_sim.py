"""Exact SCPI exchanges of the PXA driver against the pyvisa-sim description."""

from __future__ import annotations

import pytest

from raptar_twin.backends.clock import SimClock
from raptar_twin.backends.pxa.driver import (
    SIM_MALFORMED_RESOURCE,
    SIM_RESOURCE,
    PxaAnalyzer,
)
from raptar_twin.backends.pxa.scpi import AnalyzerSettings
from raptar_twin.errors import InstrumentError

from .conftest import NO_ERROR, SIM_TIMEOUT_S, expected_protocol

# attribute -> [(value, exact set command, exact get response, parsed value)], two values each so a
# get that ignored the set (or answered a default) fails.
SETTING_CASES = {
    "center_hz": [(60.5e9, ":SENS:FREQ:CENT 60500000000.0", "6.05000000000000E+10", 60.5e9),
                  (1e9, ":SENS:FREQ:CENT 1000000000.0", "1.00000000000000E+09", 1e9)],
    "span_hz": [(20e6, ":SENS:FREQ:SPAN 20000000.0", "2.00000000000000E+07", 20e6),
                (1.5e3, ":SENS:FREQ:SPAN 1500.0", "1.50000000000000E+03", 1.5e3)],
    "rbw_hz": [(1e6, ":SENS:BAND:RES 1000000.0", "1.00000000000000E+06", 1e6),
               (30.0, ":SENS:BAND:RES 30.0", "3.00000000000000E+01", 30.0)],
    "vbw_hz": [(3e5, ":SENS:BAND:VID 300000.0", "3.00000000000000E+05", 3e5),
               (10.0, ":SENS:BAND:VID 10.0", "1.00000000000000E+01", 10.0)],
    "detector": [("POS", ":SENS:DET:TRAC1 POS", "POS", "POS"),
                 ("samp", ":SENS:DET:TRAC1 SAMP", "SAMP", "SAMP")],
    "trace_type": [("MAXH", ":TRAC1:TYPE MAXH", "MAXH", "MAXH"),
                   ("WRIT", ":TRAC1:TYPE WRIT", "WRIT", "WRIT")],
    "sweep_points": [(1001, ":SENS:SWE:POIN 1001", "1001", 1001),
                     (11, ":SENS:SWE:POIN 11", "11", 11)],
    "reference_level_dbm": [(-10.0, ":DISP:WIND:TRAC:Y:RLEV -10.0", "-1.00000000000000E+01", -10.0),
                            (5.5, ":DISP:WIND:TRAC:Y:RLEV 5.5", "5.50000000000000E+00", 5.5)],
    "data_format": [("REAL,32", ":FORM:DATA REAL,32", "REAL,32", "REAL,32"),
                    ("ASC", ":FORM:DATA ASC", "ASC", "ASC")],
    "byte_order": [("SWAP", ":FORM:BORD SWAP", "SWAP", "SWAP"),
                   ("NORM", ":FORM:BORD NORM", "NORM", "NORM")],
    "input_port": [("EMIX", ":SENS:FEED EMIX", "EMIX", "EMIX"),
                   ("RF", ":SENS:FEED RF", "RF", "RF")],
    "mixer_band": [("W", ":SENS:MIX:BAND W", "W", "W"),
                   ("V", ":SENS:MIX:BAND V", "V", "V")],
    "hold_count": [(20, ":SENS:AVER:COUN 20", "20", 20),
                   (10000, ":SENS:AVER:COUN 10000", "10000", 10000)],
    "continuous_sweep": [(False, ":INIT:CONT 0", "0", False),
                         (True, ":INIT:CONT 1", "1", True)],
}
READ_ONLY_CASES = {"sweep_time_s": (":SENS:SWE:TIME?", "+1.00000000000000E-003", 1e-3)}
BAD_VALUES = {
    "center_hz": 2e12, "span_hz": 0.0, "rbw_hz": 9e6, "vbw_hz": "1 MHz", "detector": "PEAK",
    "trace_type": "HOLD", "sweep_points": 1.5, "reference_level_dbm": 31.0, "data_format": "INT,32",
    "byte_order": "LITTLE", "input_port": "USB", "mixer_band": "X", "hold_count": 0, "continuous_sweep": 1,
}
CONFIGURE_SCRIPT = [
    ("*CLS", None), (":INIT:CONT 0", None), (":SENS:FEED EMIX", None), (":SENS:MIX:BAND V", None),
    (":SENS:FREQ:CENT 60500000000.0", None), (":SENS:FREQ:SPAN 20000000.0", None),
    (":SENS:BAND:RES 1000000.0", None), (":SENS:BAND:VID 1000000.0", None), (":SENS:DET:TRAC1 POS", None),
    (":TRAC1:TYPE MAXH", None), (":SENS:SWE:POIN 11", None), (":DISP:WIND:TRAC:Y:RLEV -10.0", None),
    (":FORM:DATA ASC", None), (":FORM:BORD NORM", None), NO_ERROR,
    (":SENS:SWE:TIME?", "+1.00000000000000E-003"),
]
SIM_TRACE = ("-7.012000000E+001,-6.988000000E+001,-7.031000000E+001,-6.954000000E+001,-6.102000000E+001,"
             "-2.778000000E+001,-6.097000000E+001,-6.991000000E+001,-7.007000000E+001,-6.979000000E+001,"
             "-7.015000000E+001")
SIM_SETTINGS = AnalyzerSettings(sweep_points=11)


def test_every_driver_setting_has_a_protocol_case():
    descriptors = PxaAnalyzer.settings_descriptors()
    assert set(SETTING_CASES) | set(READ_ONLY_CASES) == set(descriptors)
    assert set(BAD_VALUES) == set(SETTING_CASES)
    assert {n for n, d in descriptors.items() if d.read_only} == set(READ_ONLY_CASES)


@pytest.mark.parametrize("name", sorted(SETTING_CASES))
def test_setting_exact_set_and_get(sim_pxa, name):
    descriptor = PxaAnalyzer.settings_descriptors()[name]
    for value, set_command, response, parsed in SETTING_CASES[name]:
        with expected_protocol(sim_pxa, [(set_command, None), NO_ERROR, (descriptor.get_cmd, response)]):
            setattr(sim_pxa, name, value)
            assert sim_pxa.pop_errors() == []  # the simulated PXA accepted the command
            assert getattr(sim_pxa, name) == parsed


@pytest.mark.parametrize("name", sorted(READ_ONLY_CASES))
def test_read_only_setting_exact_get(sim_pxa, name):
    command, response, parsed = READ_ONLY_CASES[name]
    with expected_protocol(sim_pxa, [(command, response)]):
        assert getattr(sim_pxa, name) == pytest.approx(parsed)
    with pytest.raises(AttributeError), expected_protocol(sim_pxa, []):
        setattr(sim_pxa, name, 1.0)


@pytest.mark.parametrize("name", sorted(BAD_VALUES))
def test_invalid_setting_is_rejected_before_anything_is_sent(sim_pxa, name):
    with pytest.raises(ValueError, match=name), expected_protocol(sim_pxa, []):
        setattr(sim_pxa, name, BAD_VALUES[name])


def test_identify(sim_pxa):
    with expected_protocol(sim_pxa, [("*IDN?", "Keysight Technologies,N9030B,SIM0000001,A.33.03")]):
        assert sim_pxa.identify().startswith("Keysight Technologies,N9030B")


def test_configure_exact_script(sim_pxa):
    with expected_protocol(sim_pxa, CONFIGURE_SCRIPT):
        sim_pxa.configure(SIM_SETTINGS)


def test_configure_on_the_rf_input_does_not_touch_the_mixer(sim_pxa):
    script = [e for e in CONFIGURE_SCRIPT if e[0] != ":SENS:MIX:BAND V"]
    script = [(":SENS:FEED RF", None) if e[0] == ":SENS:FEED EMIX" else e for e in script]
    script = [(":SENS:FREQ:CENT 10000000000.0", None) if e[0].startswith(":SENS:FREQ:CENT") else e for e in script]
    with expected_protocol(sim_pxa, script):
        sim_pxa.configure(AnalyzerSettings(sweep_points=11, input_port="RF", center_hz=10e9))


def test_read_settings_exact_script(sim_pxa):
    sim_pxa.configure(SIM_SETTINGS)
    script = [
        (":SENS:FEED?", "EMIX"), (":SENS:MIX:BAND?", "V"), (":SENS:FREQ:CENT?", "6.05000000000000E+10"),
        (":SENS:FREQ:SPAN?", "2.00000000000000E+07"), (":SENS:BAND:RES?", "1.00000000000000E+06"),
        (":SENS:BAND:VID?", "1.00000000000000E+06"), (":SENS:DET:TRAC1?", "POS"), (":TRAC1:TYPE?", "MAXH"),
        (":SENS:SWE:POIN?", "11"), (":DISP:WIND:TRAC:Y:RLEV?", "-1.00000000000000E+01"), (":FORM:DATA?", "ASC"),
    ]
    with expected_protocol(sim_pxa, script):
        assert sim_pxa.read_settings() == SIM_SETTINGS


def test_acquire_exact_script(sim_pxa):
    sim_pxa.configure(SIM_SETTINGS)
    clock = SimClock()
    acquire = [(":SENS:AVER:COUN 20", None), (":TRAC:CLE TRACE1", None), (":INIT:IMM", None), NO_ERROR,
               ("*OPC?", "1"), (":TRAC:DATA? TRACE1", SIM_TRACE)]
    with expected_protocol(sim_pxa, acquire):
        a = sim_pxa.acquire(0.02, clock)  # 20 ms dwell / 1 ms sweeps = 20 held sweeps
    assert (a.power_dbm, a.freq_hz, a.hold_count) == (-27.78, 60.5e9, 20)
    assert len(a.trace_dbm) == 11 and a.trace_dbm[0] == -70.12
    assert a.noise_floor_dbm == pytest.approx(-69.99)  # median of the points > 3 RBW from the peak
    assert (a.started_s, a.finished_s) == (0.0, 0.02)  # the dwell ran on the given clock
    # same dwell again: the hold count is already right and is not re-sent
    with expected_protocol(sim_pxa, acquire[1:]):
        sim_pxa.acquire(0.02, clock)


def test_acquire_before_configure_sends_nothing(sim_pxa):
    fresh = PxaAnalyzer(sim_pxa.resource, timeout_s=SIM_TIMEOUT_S)
    with pytest.raises(InstrumentError, match="configure"), expected_protocol(fresh, []):
        fresh.acquire(1.0, SimClock())


def test_unknown_command_reaches_the_error_queue(sim_pxa):
    """What configure() relies on: a rejected command shows up in SYST:ERR?."""
    with expected_protocol(sim_pxa, [(":SENS:FREQ:CENT 0.5", None), (":SYST:ERR?", '-113,"Undefined header"'),
                                     NO_ERROR]):
        sim_pxa.write(":SENS:FREQ:CENT 0.5")  # below the sim's 10 Hz minimum (the setting would refuse it)
        assert sim_pxa.pop_errors() == ['-113,"Undefined header"']


def test_malformed_trace_is_an_instrument_error_not_a_number():
    with PxaAnalyzer(SIM_MALFORMED_RESOURCE, timeout_s=SIM_TIMEOUT_S) as pxa:
        pxa.configure(SIM_SETTINGS)
        with pytest.raises(InstrumentError, match="malformed trace"):
            pxa.acquire(0.02, SimClock())


def test_expected_protocol_fails_on_unused_and_unexpected_exchanges(sim_pxa):
    idn = ("*IDN?", "Keysight Technologies,N9030B,SIM0000001,A.33.03")
    with pytest.raises(AssertionError, match="never used"):
        with expected_protocol(sim_pxa, [idn, idn]):
            sim_pxa.identify()
    with pytest.raises(AssertionError, match="extra"):
        with expected_protocol(sim_pxa, [idn]):
            sim_pxa.identify()
            sim_pxa.identify()
    with pytest.raises(AssertionError, match="exchange 0"):
        with expected_protocol(sim_pxa, [("*IDN?", "someone else")]):
            sim_pxa.identify()


MARKER_SETTINGS = AnalyzerSettings(sweep_points=11, power_from="marker")
MARKER_CONFIGURE = CONFIGURE_SCRIPT[:-2] + [(":CALC:MARK1:MODE POS", None), (":CALC:MARK1:TRAC 1", None),
                                            *CONFIGURE_SCRIPT[-2:]]
MARKER_READ = [(":CALC:MARK1:X?", "+6.05000000000000E+010"), (":CALC:MARK1:Y?", "-2.77800000000000E+001")]


def test_marker_power_configure_and_acquire_exact_script(sim_pxa):
    """power_from = "marker": configure puts a normal marker 1 on trace 1; acquire fetches the
    trace as before (noise floor, record) and reads P_rx from marker 1 after a peak search."""
    with expected_protocol(sim_pxa, MARKER_CONFIGURE):
        sim_pxa.configure(MARKER_SETTINGS)
    acquire = [(":SENS:AVER:COUN 20", None), (":TRAC:CLE TRACE1", None), (":INIT:IMM", None), NO_ERROR,
               ("*OPC?", "1"), (":TRAC:DATA? TRACE1", SIM_TRACE), (":CALC:MARK1:MAX", None), *MARKER_READ]
    with expected_protocol(sim_pxa, acquire):
        a = sim_pxa.acquire(0.02, SimClock())
    assert (a.power_dbm, a.freq_hz, a.hold_count) == (-27.78, 60.5e9, 20)
    assert a.noise_floor_dbm == pytest.approx(-69.99)
    assert sim_pxa.read_settings() == MARKER_SETTINGS  # the extraction reads back as configured


def test_marker_at_fc_places_the_marker_instead_of_searching():
    with PxaAnalyzer(SIM_RESOURCE, timeout_s=SIM_TIMEOUT_S, power_extraction="center") as pxa:
        pxa.configure(MARKER_SETTINGS)
        with expected_protocol(pxa, [(":CALC:MARK1:X 60500000000.0", None), *MARKER_READ]):
            assert pxa.read_marker(MARKER_SETTINGS) == (-27.78, 60.5e9)
