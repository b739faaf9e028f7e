"""What the analyzer refuses reaches a user as the project's error tree, with the same one-line
messages, and stays a ValueError for code that catches that around a setting or an answer."""

from __future__ import annotations

import pytest

from raptar_twin.backends.clock import SimClock
from raptar_twin.backends.pxa.driver import SIM_RESOURCE, PxaAnalyzer
from raptar_twin.backends.pxa.scpi import (
    AnalyzerSettings,
    ConvergedDwell,
    analyze_trace,
    parse_bool,
    parse_data_format,
    parse_int,
    parse_number,
    parse_token,
)
from raptar_twin.errors import AnalyzerSettingError, InstrumentError, MalformedAnswer, RaptarError

from .conftest import expected_protocol


def _refusal(call, error: type[Exception]) -> str:
    with pytest.raises(error) as info:
        call()
    assert isinstance(info.value, RaptarError) and isinstance(info.value, ValueError)
    return str(info.value)


def test_a_setting_out_of_range_is_an_analyzer_setting_error(sim_pxa):
    with expected_protocol(sim_pxa, []):
        message = _refusal(lambda: setattr(sim_pxa, "rbw_hz", 9e6), AnalyzerSettingError)
    assert message == "rbw_hz: must be in [1, 8e+06] Hz, got 9e+06"
    with expected_protocol(sim_pxa, []):
        message = _refusal(lambda: sim_pxa.acquire(0.0, SimClock()), AnalyzerSettingError)
    assert message == "dwell_s must be a positive number, got 0.0"


def test_driver_options_are_checked_before_anything_opens():
    assert _refusal(lambda: PxaAnalyzer(SIM_RESOURCE, timeout_s=0), AnalyzerSettingError) \
        == "timeout_s must be > 0, got 0"
    assert _refusal(lambda: PxaAnalyzer(SIM_RESOURCE, power_extraction="mean"), AnalyzerSettingError) \
        == "power_extraction must be one of peak, center"


def test_value_types_refuse_with_the_setting_named():
    assert _refusal(lambda: AnalyzerSettings(detector="PEAK"), AnalyzerSettingError).startswith("detector: ")
    assert _refusal(lambda: AnalyzerSettings(center_hz=50e9), AnalyzerSettingError).startswith("center_hz/span_hz: ")
    assert _refusal(lambda: ConvergedDwell(stable_reads=0), AnalyzerSettingError) \
        == "stable_reads: must be an integer >= 1, got 0"


@pytest.mark.parametrize(("parse", "text", "message"), [
    (parse_number, "abc", "not a number: 'abc'"),
    (parse_number, "9.91E37", "not a finite number: '9.91E37'"),
    (parse_int, "1.5", "not an integer: '1.5'"),
    (parse_bool, "maybe", "not a boolean: 'maybe'"),
    (parse_token, '""', "empty response"),
    (parse_data_format, "INT,32", "unsupported data format 'INT,32'; supported: ASC, REAL,32"),
])
def test_an_unclean_answer_is_a_malformed_answer(parse, text, message):
    assert _refusal(lambda: parse(text), MalformedAnswer) == message
    assert issubclass(MalformedAnswer, InstrumentError)


def test_a_malformed_trace_is_a_malformed_answer():
    assert _refusal(lambda: analyze_trace([], 60.5e9, 20e6, 1e6), MalformedAnswer) == "trace is empty"
    assert _refusal(lambda: analyze_trace([1e3], 60.5e9, 20e6, 1e6), MalformedAnswer) \
        == "trace values outside [-250, 60] dBm"
