"""analyze_trace on synthetic traces built by hand: a Gaussian RBW tone anywhere in the span on a
flat floor, so that peak and centre extraction cannot be confused."""

from __future__ import annotations

import math

import numpy as np
import pytest

from raptar_twin.backends.pxa.scpi import analyze_trace

CENTER_HZ = 60.5e9
SPAN_HZ = 10e6
RBW_HZ = 1e6
POINTS = 1001
FLOOR_DBM = -70.0
TONE_DBM = -31.0


def synthetic_trace(tone_hz: float) -> np.ndarray:
    f = CENTER_HZ + np.linspace(-SPAN_HZ / 2, SPAN_HZ / 2, POINTS)
    # Gaussian RBW filter: -3.01 dB at +-RBW/2
    tone_mw = 10 ** (TONE_DBM / 10) * np.exp(-4 * math.log(2) * ((f - tone_hz) / RBW_HZ) ** 2)
    return 10 * np.log10(tone_mw + 10 ** (FLOOR_DBM / 10))


@pytest.mark.parametrize("offset_hz", [-4.0e6, -1.5e6, 0.0, 0.73e6, 3.3e6])
def test_peak_is_the_tone_wherever_it_lies(offset_hz):
    power, freq, floor = analyze_trace(synthetic_trace(CENTER_HZ + offset_hz), CENTER_HZ, SPAN_HZ,
                                       RBW_HZ, "peak")
    assert power == pytest.approx(TONE_DBM, abs=0.01)
    assert freq == pytest.approx(CENTER_HZ + offset_hz, abs=SPAN_HZ / (POINTS - 1))
    assert floor == pytest.approx(FLOOR_DBM, abs=0.01)


def test_centre_extraction_reads_the_centre_bin_on_the_rbw_skirt():
    offset_hz = RBW_HZ  # one RBW off: exp(-4 ln 2) = -12.04 dB
    power, freq, _ = analyze_trace(synthetic_trace(CENTER_HZ + offset_hz), CENTER_HZ, SPAN_HZ,
                                   RBW_HZ, "center")
    assert freq == pytest.approx(CENTER_HZ)
    assert power == pytest.approx(TONE_DBM - 12.04, abs=0.01)


@pytest.mark.parametrize("trace,problem", [([], "empty"), ([-50.0, math.nan], "non-finite"),
                                           ([-50.0, 1e9], "outside")])
def test_malformed_traces_are_refused(trace, problem):
    with pytest.raises(ValueError, match=problem):
        analyze_trace(trace, CENTER_HZ, SPAN_HZ, RBW_HZ)


# -- SCPI value types, parsers and validators (scpi.py), pinned down by mutation testing -------

from raptar_twin.backends.pxa.scpi import (
    AnalyzerSettings,
    format_number,
    parse_bool,
    parse_data_format,
    parse_int,
    parse_number,
    parse_numbers,
    parse_token,
    strict_bool,
    strict_discrete_set,
    strict_int_range,
    strict_range,
    trace_frequencies_hz,
)


@pytest.mark.parametrize("text, value", [("+6.05000000E+010", 60.5e9), (" -10.5\n", -10.5),
                                         ("1001", 1001.0), ("9.9E37", 9.9e37)])
def test_parse_number_reads_nr1_nr2_nr3(text, value):
    assert parse_number(text) == value


@pytest.mark.parametrize("text", ["nan", "NaN", "inf", "-inf", "9.91E37", "+9.91000000E+037",
                                  "-9.91E37", "1e300"])
def test_parse_number_refuses_nan_inf_and_the_scpi_not_a_number(text):
    with pytest.raises(ValueError, match=r"^not a finite number: "):
        parse_number(text)


def test_parse_number_and_parse_int_messages():
    with pytest.raises(ValueError, match=r"^not a number: 'abc'$"):
        parse_number("abc")
    assert parse_int("+1.00100000E+003") == 1001 and type(parse_int("1001")) is int
    with pytest.raises(ValueError, match=r"^not an integer: '10.5'$"):
        parse_int("10.5")


def test_parse_numbers_reads_a_trace_as_parse_number_reads_each_value():
    rng = np.random.default_rng(3)
    values = rng.normal(-70.0, 15.0, 1001)
    text = ",".join(f"{v:.9E}" for v in values) + "\n"
    parsed = parse_numbers(text)
    assert parsed.dtype == float and parsed.tolist() == [parse_number(t) for t in text.split(",")]
    assert parse_numbers(" +6.05000000E+010, -10.5 ,1001").tolist() == [60.5e9, -10.5, 1001.0]


@pytest.mark.parametrize("bad, message", [("-3.1E+01#!", r"^not a number: '-3.1E\+01#!'$"),
                                          ("", r"^not a number: ''$"),
                                          ("nan", r"^not a finite number: 'nan'$"),
                                          ("9.91E37", r"^not a finite number: '9.91E37'$"),
                                          ("-inf", r"^not a finite number: '-inf'$")])
def test_parse_numbers_names_the_first_bad_value(bad, message):
    with pytest.raises(ValueError, match=message):
        parse_numbers(f"-70.5,{bad},-71.25")


@pytest.mark.parametrize("text, value", [("ON", True), ("on", True), (" 1\n", True),
                                         ("OFF", False), ("off", False), ("0", False)])
def test_parse_bool_accepts_on_off_in_any_case_and_1_0(text, value):
    assert parse_bool(text) is value


@pytest.mark.parametrize("text", ["2", "yes", "", "TRUE"])
def test_parse_bool_refuses_anything_else(text):
    with pytest.raises(ValueError, match=rf"^not a boolean: {text!r}$"):
        parse_bool(text)


def test_parse_token_strips_quotes_and_upper_cases():
    assert parse_token('"pos"\n') == "POS"
    assert parse_token(" MAXH ") == "MAXH"
    with pytest.raises(ValueError, match=r"^empty response$"):
        parse_token('""\n')


@pytest.mark.parametrize("text, value", [("ASC,8", "ASC"), ("asc", "ASC"), ("REAL,32", "REAL,32"),
                                         ("REAL, 32", "REAL,32"), ('"real,32"', "REAL,32")])
def test_parse_data_format_normalizes(text, value):
    assert parse_data_format(text) == value


def test_parse_data_format_refuses_unsupported_formats():
    with pytest.raises(ValueError) as exc:
        parse_data_format("INT,32")
    assert str(exc.value) == "unsupported data format 'INT,32'; supported: ASC, REAL,32"


@pytest.mark.parametrize("value, text", [(60.5e9, "60500000000.0"), (-10.0, "-10.0"),
                                         (1001, "1001"), (np.int64(5), "5"), (True, "1.0"),
                                         (1e-7, "1.000000000000E-07"),
                                         (1e15, "1.000000000000E+15"), (0.25, "0.25")])
def test_format_number(value, text):
    assert format_number(value) == text


def test_strict_range_accepts_numbers_inside_including_the_bounds():
    check = strict_range(1.0, 10.0, unit="Hz")
    assert check(1.0) == 1.0 and check(10.0) == 10.0
    assert check(5) == 5.0 and type(check(5)) is float
    assert check(np.float32(2.5)) == 2.5 and check(np.int64(3)) == 3.0


@pytest.mark.parametrize("value, message", [
    (0.5, "must be in [1, 10] Hz, got 0.5"), (10.5, "must be in [1, 10] Hz, got 10.5"),
    (math.nan, "must be in [1, 10] Hz, got nan"), (math.inf, "must be in [1, 10] Hz, got inf"),
    (True, "must be a number in [1, 10] Hz, got True"),
    ("5", "must be a number in [1, 10] Hz, got '5'"),
])
def test_strict_range_refusals_name_the_range_and_unit(value, message):
    with pytest.raises(ValueError) as exc:
        strict_range(1.0, 10.0, unit="Hz")(value)
    assert str(exc.value) == message


def test_strict_range_without_unit_has_no_suffix():
    with pytest.raises(ValueError) as exc:
        strict_range(1.0, 10.0)(0.5)
    assert str(exc.value) == "must be in [1, 10], got 0.5"


def test_strict_int_range_accepts_integers_and_integral_floats():
    check = strict_int_range(1, 100001)
    for value, expected in [(1, 1), (100001, 100001), (1001.0, 1001), (np.int64(7), 7),
                            (np.float64(7.0), 7)]:
        out = check(value)
        assert out == expected and type(out) is int


@pytest.mark.parametrize("value", [0, 100002, 10.5, True, "5", None])
def test_strict_int_range_refuses(value):
    with pytest.raises(ValueError) as exc:
        strict_int_range(1, 100001)(value)
    assert str(exc.value) == f"must be an integer in [1, 100001], got {value!r}"


def test_strict_discrete_set_is_case_insensitive_and_returns_the_canonical_spelling():
    check = strict_discrete_set(("AVER", "REAL,32", "Auto"))
    assert check("aver") == "AVER"
    assert check(" real,32 ") == "REAL,32"
    assert check("AUTO") == "Auto"
    for bad in ("peak", 5, None):
        with pytest.raises(ValueError) as exc:
            check(bad)
        assert str(exc.value) == f"must be one of AVER, REAL,32, Auto, got {bad!r}"


def test_strict_bool_accepts_only_booleans():
    assert strict_bool(True) is True
    assert strict_bool(np.bool_(False)) is False
    for bad in (1, "true", None):
        with pytest.raises(ValueError) as exc:
            strict_bool(bad)
        assert str(exc.value) == f"must be true or false, got {bad!r}"


def test_analyzer_settings_are_cleaned_to_canonical_values():
    s = AnalyzerSettings(detector="pos", trace_type="maxh", sweep_points=1001.0,
                         data_format="real,32", input_port="emix", mixer_band="v")
    assert (s.detector, s.trace_type, s.data_format, s.input_port, s.mixer_band) == (
        "POS", "MAXH", "REAL,32", "EMIX", "V")
    assert s.sweep_points == 1001 and type(s.sweep_points) is int


def test_analyzer_settings_errors_name_the_field():
    with pytest.raises(ValueError) as exc:
        AnalyzerSettings(span_hz=0.0)
    assert str(exc.value) == "span_hz: must be in [10, 1.1e+12] Hz, got 0"


# V band is 50..75 GHz; span 20 MHz -> the sweep is center +- 10 MHz
@pytest.mark.parametrize("center_hz", [50.01e9, 74.99e9, 60.5e9])
def test_emix_sweep_reaching_exactly_the_mixer_band_edge_is_accepted(center_hz):
    s = AnalyzerSettings(center_hz=center_hz, span_hz=20e6, input_port="EMIX", mixer_band="V")
    assert s.center_hz == center_hz


@pytest.mark.parametrize("center_hz, start, stop", [(50.009e9, "4.9999e+10", "5.0019e+10"),
                                                    (74.991e9, "7.4981e+10", "7.5001e+10")])
def test_emix_sweep_leaving_the_mixer_band_on_either_side_is_refused(center_hz, start, stop):
    with pytest.raises(ValueError) as exc:
        AnalyzerSettings(center_hz=center_hz, span_hz=20e6, input_port="EMIX", mixer_band="V")
    assert str(exc.value) == (f"center_hz/span_hz: sweep {start}..{stop} Hz leaves mixer band "
                              "V (5e+10..7.5e+10 Hz)")


def test_mixer_band_is_checked_only_on_the_emix_input():
    AnalyzerSettings(center_hz=10e9, span_hz=20e6, input_port="RF")  # no exception
    AnalyzerSettings(center_hz=80e9, span_hz=20e6, input_port="EMIX", mixer_band="E")
    with pytest.raises(ValueError, match="leaves mixer band V"):
        AnalyzerSettings(center_hz=80e9, span_hz=20e6, input_port="EMIX", mixer_band="V")


def test_trace_frequencies_of_one_two_and_five_points():
    assert trace_frequencies_hz(60.5e9, 10e6, 1).tolist() == [60.5e9]
    assert trace_frequencies_hz(60.5e9, 10e6, 2).tolist() == [60.495e9, 60.505e9]
    assert trace_frequencies_hz(100.0, 40.0, 5).tolist() == [80.0, 90.0, 100.0, 110.0, 120.0]


def test_plausible_window_edges_are_accepted():
    power, _, floor = analyze_trace([-250.0, -100.0, 60.0], CENTER_HZ, SPAN_HZ, RBW_HZ)
    # 3 points over 10 MHz are 5 MHz apart (> 3 RBW): both other bins are floor
    assert power == 60.0 and floor == -175.0


@pytest.mark.parametrize("trace", [[-250.001, -100.0], [-100.0, 60.001]])
def test_just_outside_the_plausible_window_is_refused(trace):
    with pytest.raises(ValueError, match=r"^trace values outside \[-250, 60\] dBm$"):
        analyze_trace(trace, CENTER_HZ, SPAN_HZ, RBW_HZ)


def test_malformed_trace_messages():
    with pytest.raises(ValueError, match=r"^trace is empty$"):
        analyze_trace([], CENTER_HZ, SPAN_HZ, RBW_HZ)
    with pytest.raises(ValueError, match=r"^trace contains non-finite values$"):
        analyze_trace([-50.0, math.inf], CENTER_HZ, SPAN_HZ, RBW_HZ)
    with pytest.raises(ValueError) as exc:
        analyze_trace([-50.0], CENTER_HZ, SPAN_HZ, RBW_HZ, "max")
    assert str(exc.value) == "extraction must be one of peak, center, got 'max'"


def test_bins_exactly_three_rbw_from_the_peak_belong_to_the_tone():
    # 9 points over 8 MHz: 1 MHz apart; RBW 1 MHz -> bins 1 and 7 are exactly 3 RBW away
    trace = [-80.0, -60.0, -50.0, -40.0, -10.0, -40.0, -50.0, -60.0, -80.0]
    power, freq, floor = analyze_trace(trace, 60.5e9, 8e6, 1e6)
    assert (power, freq) == (-10.0, 60.5e9)
    assert floor == -80.0  # median of bins 0 and 8 only


def test_one_point_trace_has_no_floor():
    power, freq, floor = analyze_trace([-30.0], 60.5e9, 10e6, 1e6)
    assert (power, freq) == (-30.0, 60.5e9)
    assert math.isnan(floor)


@pytest.mark.parametrize("span_hz, rbw_hz, vbw_hz, points, seconds", [
    (1e9, 1e5, 3e5, 1001, 0.2),        # 2 * 1e9 / (1e5 * 1e5): the RBW limits
    (1e9, 1e5, 1e4, 1001, 2.0),        # 2 * 1e9 / (1e5 * 1e4): the narrower VBW limits
    (20e6, 1e6, 1e6, 1001, 1.001e-3),  # 4e-5 s by the formula < 1 us per point
])
def test_auto_sweep_time_by_hand(span_hz, rbw_hz, vbw_hz, points, seconds):
    from raptar_twin.backends.pxa.scpi import auto_sweep_time_s

    assert auto_sweep_time_s(span_hz, rbw_hz, vbw_hz, points) == pytest.approx(seconds, rel=1e-12)


def test_acquisition_frequencies_follow_its_trace_and_snr_is_power_minus_floor():
    from raptar_twin.backends.pxa.scpi import Acquisition

    acq = Acquisition(power_dbm=-31.0, freq_hz=60.5e9, trace_dbm=(-70.0, -31.0, -69.0),
                      sweep_time_s=0.01, hold_count=3, center_hz=60.5e9, span_hz=10e6,
                      rbw_hz=1e6, noise_floor_dbm=-69.5, started_s=1.0, finished_s=1.03)
    assert acq.trace_frequencies_hz().tolist() == [60.495e9, 60.5e9, 60.505e9]
    assert acq.snr_db == pytest.approx(38.5)
