"""The virtual PXA's own SCPI behaviour: parsing, error queue, MAX-HOLD semantics, sweep time."""

from __future__ import annotations

import argparse
import math
import struct
import threading
import time

import numpy as np
import pytest

from raptar_twin.backends.clock import SimClock
from raptar_twin.backends.pxa.driver import PxaAnalyzer
from raptar_twin.backends.pxa.emulator import StaticPoseSource, VirtualPXA
from raptar_twin.backends.pxa.markers import find_peaks
from raptar_twin.backends.pxa.scpi import auto_sweep_time_s
from raptar_twin.backends.pxa.sweep import SCREEN_DEPTH_DB
from raptar_twin.cli import cmd_serve_analyzer
from raptar_twin.rf import RfConfig, build_rf_model

from .conftest import probe_on_boresight

SETUP = [":INIT:CONT 0", ":SENS:FEED EMIX", ":SENS:MIX:BAND V", ":SENS:FREQ:CENT 60.5 GHz",
         ":SENS:FREQ:SPAN 20 MHz", ":SENS:BAND:RES 1 MHz", ":SENS:BAND:VID 1 MHz", ":SENS:DET:TRAC1 POS",
         ":TRAC1:TYPE MAXH", ":SENS:SWE:POIN 1001", ":DISP:WIND:TRAC:Y:RLEV -10"]
FLOOR_DBM = -70.0  # default DANL -130 dBm/Hz in 1 MHz
NOISE_BINS = slice(0, 300)  # > 4 MHz below the 60.5 GHz tone: noise only


def emulator(noise: bool = True, seed: int = 5, **rf) -> VirtualPXA:
    model = build_rf_model(RfConfig(**rf))
    e = VirtualPXA(model, StaticPoseSource(*probe_on_boresight(0.05)), SimClock(), np.random.default_rng(seed), noise)
    for command in SETUP:
        assert e.handle(command) is None
    assert e.handle(":SYST:ERR?") == b'+0,"No error"'
    return e


def ask(e: VirtualPXA, command: str) -> str:
    reply = e.handle(command)
    assert reply is not None, command
    return reply.decode()


def trace(e: VirtualPXA) -> np.ndarray:
    return np.array([float(v) for v in ask(e, ":TRAC:DATA? TRACE1").split(",")])


def sweep(e: VirtualPXA, count: int) -> np.ndarray:
    e.handle(f":SENS:AVER:COUN {count}")
    e.handle(":INIT:IMM")
    assert ask(e, "*OPC?") == "1"
    return trace(e)


def test_long_short_and_optional_forms_with_units():
    e = emulator()
    assert float(ask(e, "SENSe:FREQuency:CENTer?")) == 60.5e9
    assert float(ask(e, ":FREQ:CENT?")) == 60.5e9  # [:SENSe] is optional
    e.handle("bandwidth:resolution 300 kHz")
    assert float(ask(e, ":SENS:BWID:RES?")) == 3e5
    assert ask(e, ":FORM:DATA?") == "ASC,8"
    assert ask(e, ":SENS:DET:TRACE1?") == "POS"
    e.handle(":SENS:DET:TRAC1 SAMPle")
    assert ask(e, ":SENS:DET:TRAC?") == "SAMP"
    assert ask(e, "*IDN?").split(",")[1] == "N9030B"


@pytest.mark.parametrize("command,error", [
    (":FOO:BAR 1", '-113,"Undefined header"'),
    (":SENS:FREQU:CENT 1e9", '-113,"Undefined header"'),  # neither short nor long form
    (":TRAC1:TYPE HOLD", '-224,"Illegal parameter value"'),
    (":SENS:BAND:RES fast", '-104,"Data type error"'),
    (":SENS:BAND:RES", '-109,"Missing parameter"'),
    (":SENS:BAND:RES 1e9", '-222,"Data out of range"'),
    (":SENS:FREQ:CENT 40 GHz", '-222,"Data out of range"'),  # outside the V-band mixer
])
def test_errors_are_queued_in_order(command, error):
    e = emulator()
    assert e.handle(command) is None
    assert e.handle("*IDN") is None  # a query header used as a command is undefined too
    assert ask(e, ":SYST:ERR?") == error
    assert ask(e, ":SYST:ERR?") == '-113,"Undefined header"'
    assert ask(e, ":SYST:ERR?") == '+0,"No error"'


def test_out_of_range_values_are_clipped():
    e = emulator()
    e.handle(":SENS:BAND:RES 1e9")
    assert float(ask(e, ":SENS:BAND:RES?")) == 8e6
    e.handle(":SENS:FREQ:CENT 80 GHz")
    assert float(ask(e, ":SENS:FREQ:CENT?")) == 75e9


def test_rst_restores_preset_and_cls_clears_errors():
    e = emulator()
    e.handle(":FOO")
    e.handle("*RST")
    assert float(ask(e, ":SENS:FREQ:CENT?")) == 13.255e9
    assert ask(e, ":INIT:CONT?") == "1" and ask(e, ":TRAC1:TYPE?") == "WRIT"
    e.handle("*CLS")
    assert ask(e, ":SYST:ERR?") == '+0,"No error"'


def test_sweep_time_formula_and_opc_advances_the_clock():
    assert auto_sweep_time_s(20e6, 10e3, 10e3, 1001) == pytest.approx(0.4)  # 2 * span / RBW^2
    assert auto_sweep_time_s(20e6, 10e3, 1e3, 1001) == pytest.approx(4.0)  # VBW < RBW slows it
    assert auto_sweep_time_s(20e6, 1e6, 1e6, 1001) == pytest.approx(1.001e-3)  # 1 us per point
    e = emulator()
    e.handle(":SENS:BAND:RES 10 kHz")
    e.handle(":SENS:BAND:VID 10 kHz")
    assert float(ask(e, ":SENS:SWE:TIME?")) == pytest.approx(0.4)
    e.handle(":SENS:AVER:COUN 50")
    t0 = e.clock.now_s()
    e.handle(":INIT:IMM")
    assert ask(e, "*OPC?") == "1"
    assert e.clock.now_s() == pytest.approx(t0 + 50 * 0.4)  # the instrument "took" 50 sweeps
    e.clock.sleep(100.0)  # sequence done: *OPC? returns at once
    assert ask(e, "*OPC?") == "1" and e.clock.now_s() == pytest.approx(t0 + 120.0)


def test_max_hold_floor_matches_order_statistics():
    """Noise-only points of an N-sweep MAX HOLD: median = floor + 10 log10(-ln(1 - 0.5^(1/N)))."""
    e = emulator()
    for n in (1, 1000):
        held = sweep(e, n)
        expected = FLOOR_DBM + 10 * math.log10(-math.log(1 - 0.5 ** (1 / n)))
        assert np.median(held[NOISE_BINS]) == pytest.approx(expected, abs=0.5)


def test_settings_change_restarts_the_hold_without_clearing_the_trace():
    e = emulator()
    held = sweep(e, 1000)
    e.handle(":DISP:WIND:TRAC:Y:RLEV -5")  # a settings change
    np.testing.assert_array_equal(trace(e), held)  # trace kept ...
    fresh = sweep(e, 1)  # ... but the hold restarted: the next sweep overwrites it
    assert np.median(fresh[NOISE_BINS]) < np.median(held[NOISE_BINS]) - 5.0


def test_max_hold_keeps_the_pointwise_maximum_within_one_hold():
    e = emulator()
    e.handle(":SENS:AVER:COUN 10")
    e.handle(":INIT:IMM")
    e.clock.sleep(3 * e.sweep_time_s)
    early = trace(e)  # partial hold: 3 sweeps materialized
    assert ask(e, "*OPC?") == "1"
    late = trace(e)
    assert np.all(late >= early)
    assert np.any(late > early)


def test_trace_clear_goes_to_the_bottom_of_the_screen():
    e = emulator()
    sweep(e, 10)
    e.handle(":TRAC:CLE TRACE1")
    np.testing.assert_allclose(trace(e), -10.0 - SCREEN_DEPTH_DB)


def test_noise_free_trace_is_tone_plus_mean_floor_and_needs_the_mixer():
    e = emulator(noise=False)
    t = sweep(e, 100)
    p = e.model.received_power_dbm(*e.pose_source.true_poses(), None)
    assert t.max() == pytest.approx(10 * math.log10(10 ** (p / 10) + 10 ** (FLOOR_DBM / 10)), abs=1e-6)
    assert int(np.argmax(t)) == 500 and np.median(t[NOISE_BINS]) == pytest.approx(FLOOR_DBM, abs=1e-6)
    np.testing.assert_array_equal(sweep(e, 100), t)  # deterministic
    e.handle(":SENS:FEED RF")  # the analyzer's own input does not reach 60 GHz
    e.handle(":SENS:FREQ:CENT 45 GHz")
    assert sweep(e, 1).max() == pytest.approx(FLOOR_DBM, abs=1e-6)


def test_trace_types_write_min_hold_average():
    e = emulator()
    e.handle(":TRAC1:TYPE MINH")
    minh = sweep(e, 1000)
    e.handle(":TRAC1:TYPE WRIT")
    writ = sweep(e, 1000)
    e.handle(":TRAC1:TYPE AVER")
    aver = sweep(e, 1000)
    assert np.median(minh[NOISE_BINS]) < np.median(writ[NOISE_BINS]) - 10.0
    assert np.std(aver[NOISE_BINS]) < np.std(writ[NOISE_BINS]) / 3


def test_real32_block_framing_and_byte_order():
    e = emulator(noise=False)
    e.handle(":FORM:DATA REAL,32")
    e.handle(":SENS:SWE:POIN 11")
    first = None
    for order, fmt in (("NORM", ">"), ("SWAP", "<")):
        e.handle(f":FORM:BORD {order}")
        e.handle(":INIT:IMM")
        e.handle("*OPC?")
        block = e.handle(":TRAC:DATA? TRACE1")
        assert block[:4] == b"#244"  # 2 digits of length, 44 bytes = 11 floats
        values = struct.unpack(f"{fmt}11f", block[4:])
        first = values if first is None else first
        assert values == first  # same trace, either byte order


def test_silent_mode_and_fault_validation():
    e = emulator()
    e.stop_answering()
    assert not e.answering
    e.resume_answering()
    with pytest.raises(ValueError, match="garbage"):
        e.inject_trace_fault("slow")


def main_serve(host: str, port: int, stop_event) -> int:
    """``raptar-twin serve-analyzer --host HOST --port PORT`` in this process."""
    return cmd_serve_analyzer(argparse.Namespace(host=host, port=port, seed=0), stop_event)


def test_serve_analyzer_prints_one_resource_line_and_stops(capsys):
    stop = threading.Event()
    result = {}
    t = threading.Thread(target=lambda: result.setdefault("rc", main_serve("127.0.0.1", 0, stop)))
    t.start()
    deadline = time.monotonic() + 10.0
    out = ""
    while "\n" not in out and time.monotonic() < deadline:
        out += capsys.readouterr().out
        time.sleep(0.02)
    lines = out.splitlines()
    assert len(lines) == 1 and lines[0].startswith("TCPIP0::127.0.0.1::") and lines[0].endswith("::SOCKET")
    with PxaAnalyzer(lines[0], timeout_s=2.0) as pxa:
        assert "N9030B" in pxa.identify()
    stop.set()
    t.join(timeout=5.0)
    assert not t.is_alive() and result["rc"] == 0
    assert capsys.readouterr().out == ""


def test_serve_analyzer_exits_cleanly_on_ctrl_c(capsys):
    class CtrlC:
        def wait(self, timeout):
            raise KeyboardInterrupt

    assert main_serve("127.0.0.1", 0, CtrlC()) == 0
    assert len(capsys.readouterr().out.splitlines()) == 1


def test_random_draws_per_acquisition_do_not_depend_on_resent_settings():
    """A resumed run re-sends :SENS:AVER:COUN before its first point; with the per-point generator
    replaced (as the CLI does) the acquisition must draw exactly what the uninterrupted run drew."""
    first, resumed = emulator(seed=1), emulator(seed=1)
    for e in (first, resumed):
        e.handle(":SENS:AVER:COUN 100")
        sweep(e, 100)
    for e in (first, resumed):
        e.rng = np.random.default_rng([1, 2, 42])  # per-point reseeding, before the acquisition
    resumed.handle(":SENS:AVER:COUN 7")  # settings changes restart the hold: no draw may happen
    resumed.handle(":SENS:AVER:COUN 100")
    np.testing.assert_array_equal(sweep(first, 100), sweep(resumed, 100))


# --- markers ---------------------------------------------------------------------------------
def test_peak_search_is_the_trace_maximum_and_y_follows_the_live_trace():
    e = emulator(noise=False)
    t = sweep(e, 10)
    e.handle(":CALC:MARK3:MAX")
    assert ask(e, ":CALC:MARK3:STAT?") == "1" and ask(e, ":CALC:MARK3:MODE?") == "POS"
    assert float(ask(e, ":CALC:MARK3:X?")) == pytest.approx(60.5e9)
    assert float(ask(e, ":CALC:MARK3:Y?")) == pytest.approx(t.max(), abs=1e-6)  # ASCII: 10 digits
    e.handle(":TRAC:CLE TRACE1")  # the marker reads the trace as it is now
    assert float(ask(e, ":CALC:MARK3:Y?")) == pytest.approx(-10.0 - SCREEN_DEPTH_DB)


def test_next_peak_is_the_highest_lower_peak_with_the_excursion():
    e = emulator(seed=2)
    e.handle(":TRAC1:TYPE WRIT")  # one noisy sweep: plenty of noise peaks
    t = sweep(e, 1)
    e.handle(":CALC:MARK1:MAX")
    e.handle(":CALC:MARK1:MAX:NEXT")
    assert ask(e, ":SYST:ERR?") == '+0,"No error"'
    peaks = find_peaks(t)
    below = [i for i in peaks if t[i] < t.max()]
    expected = max(below, key=lambda i: t[i])
    assert float(ask(e, ":CALC:MARK1:Y?")) == pytest.approx(t[expected], abs=1e-6)
    assert float(ask(e, ":CALC:MARK1:X?")) == pytest.approx(60.49e9 + 20e3 * expected)


def test_next_peak_without_a_lower_peak_queues_202_and_keeps_the_marker():
    e = emulator(noise=False)  # one tone on a flat floor: no second peak
    sweep(e, 1)
    e.handle(":CALC:MARK1:MAX;:CALC:MARK1:MAX:NEXT")
    assert ask(e, ":SYST:ERR?") == '+202,"No peak found"'
    assert float(ask(e, ":CALC:MARK1:X?")) == pytest.approx(60.5e9)
    assert int(ask(e, "*ESR?")) & 8  # a device-dependent error


def test_find_peaks_applies_the_excursion_on_both_sides():
    t = np.full(101, -70.0)
    t[20], t[60], t[61], t[90] = -20.0, -40.0, -41.0, -66.0  # -66 rises only 4 dB: no peak
    t[99], t[100] = -35.0, -30.0  # rising into the edge: no fall on the right
    assert list(find_peaks(t)) == [20, 60]


def test_marker_x_snaps_to_a_trace_point_and_off_markers_answer_nan():
    e = emulator(noise=False)
    assert ask(e, ":CALC:MARK2:Y?") == ask(e, ":CALC:MARK2:X?") == "+9.91000000000000E+037"
    e.handle(":CALC:MARK2:X 60.500011 GHz")  # points every 20 kHz
    assert float(ask(e, ":CALC:MARK2:X?")) == pytest.approx(60.50002e9)
    e.handle(":CALC:MARK2:X 70 GHz")  # beyond the sweep: clipped to its end
    assert float(ask(e, ":CALC:MARK2:X?")) == pytest.approx(60.51e9)
    assert ask(e, ":SYST:ERR?") == '-222,"Data out of range"'
    e.handle(":CALC:MARK2:STAT OFF;:CALC:MARK4:STAT ON")
    assert ask(e, ":CALC:MARK2:MODE?") == "OFF"
    assert float(ask(e, ":CALC:MARK4:X?")) == pytest.approx(60.5e9)  # a new marker: center of the screen
    e.handle(":CALC:MARK:AOFF")
    assert ask(e, ":CALC:MARK4:STAT?") == "0"
    e.handle(":CALC:MARK1:MODE DELTa")
    e.handle(":CALC:MARK1:TRAC 2")
    assert ask(e, ":SYST:ERR?").startswith("-224,") and ask(e, ":SYST:ERR?").startswith("-224,")
    e.handle(":CALC:MARK13:MAX")
    assert ask(e, ":SYST:ERR?") == '-114,"Header suffix out of range"'


# --- status reporting --------------------------------------------------------------------------
@pytest.mark.parametrize("command,bit", [
    (":FOO", 32),  # -113 command error
    (":SENS:BAND:RES fast", 32),  # -104 data type error is a command error too
    (":SENS:BAND:RES 1e9", 16),  # -222 execution error
    (":SWE:TIME 1", 16),  # -221
    (":CALC:MARK1:MAX;:CALC:MARK1:MAX:NEXT", 8),  # +202 device-dependent (noise-free: no next peak)
])
def test_errors_set_their_event_status_bit_and_esr_reads_and_clears(command, bit):
    e = emulator(noise=False)
    sweep(e, 1)
    e.handle("*CLS")
    assert ask(e, "*ESR?") == "0" and ask(e, "*STB?") == "0"
    e.handle(command)
    assert int(ask(e, "*STB?")) & 4  # error queue not empty
    assert int(ask(e, "*ESR?")) == bit
    assert ask(e, "*ESR?") == "0"
    e.handle(":SYST:ERR:ALL?")
    assert ask(e, "*STB?") == "0"


def test_status_byte_summaries_and_enable_masks():
    e = emulator()
    assert int(ask(e, "*ESR?")) & 128  # power on
    e.handle("*ESE 32;*SRE 32")
    e.handle("*RST")  # the enable registers survive a reset
    assert ask(e, "*ESE?;*SRE?") == "32;32"
    e.handle(":FOO")
    assert int(ask(e, "*STB?")) == 4 | 32 | 64  # error queue, ESB, MSS
    assert ask(e, "*IDN?;*STB?").endswith(";" + str(4 | 16 | 32 | 64))  # a reply waits: MAV
    e.handle("*CLS")
    assert ask(e, "*STB?") == "0"
    e.handle("*ESE 300")
    assert ask(e, ":SYST:ERR?") == '-222,"Data out of range"' and ask(e, "*ESE?") == "32"


def test_opc_sets_the_operation_complete_bit_when_the_sweeps_are_done():
    e = emulator()
    e.handle("*CLS;:SENS:AVER:COUN 10;:INIT:IMM;*OPC")
    assert ask(e, "*ESR?") == "0"  # sweeping
    e.clock.sleep(10 * e.sweep_time_s)
    assert ask(e, "*ESR?") == "1"
    assert ask(e, "*ESR?") == "0"


def test_abort_ends_a_single_sequence_early():
    e = emulator()
    e.handle(":SENS:AVER:COUN 100;:INIT:IMM")
    e.clock.sleep(3.5 * e.sweep_time_s)
    e.handle(":ABOR")
    t0 = e.clock.now_s()
    assert ask(e, "*OPC?") == "1" and e.clock.now_s() == t0  # nothing left to wait for


def test_syst_err_all_drains_the_queue_in_order():
    e = emulator()
    e.handle(":FOO;:SENS:BAND:RES 1e9")
    assert ask(e, ":SYST:ERR:ALL?") == '-113,"Undefined header",-222,"Data out of range"'
    assert ask(e, ":SYST:ERR:ALL?") == '+0,"No error"'


def test_binary_blocks_carry_the_ascii_values_in_either_byte_order():
    e = emulator(noise=False)
    sweep(e, 1)
    text = trace(e)
    e.handle(":FORM REAL,32")
    for order, fmt in (("NORMal", ">"), ("SWAPped", "<")):
        e.handle(f":FORM:BORD {order}")
        block = e.handle(":TRAC? TRACE1")
        assert block[:6] == b"#44004"  # 4 digits of length, 1001 floats
        np.testing.assert_allclose(struct.unpack(f"{fmt}1001f", block[6:]), text, atol=1e-4)
    e.handle(":FORM ASCii")
    assert ask(e, ":FORM?") == "ASC,8"
    e.handle(":FORM REAL,64;:FORM:BORD SWAP")
    block = e.handle(":TRAC? TRACE1")
    assert block[:6] == b"#48008"  # 1001 doubles
    np.testing.assert_allclose(struct.unpack("<1001d", block[6:]), text, rtol=1e-9)  # ASCII has 10 digits
    e.handle(":FORM INTeger,32")
    assert ask(e, ":SYST:ERR?") == '-224,"Illegal parameter value"'


@pytest.mark.parametrize("average_type, expected_db", [
    ("LOG", 10 * math.log10(math.exp(-np.euler_gamma))),  # E[10 log X] of an exponential: -2.51 dB
    ("RMS", 0.0),  # the mean power
    ("SCALar", 10 * math.log10(math.pi / 4)),  # (E sqrt X)^2 = pi/4: -1.05 dB
])
def test_averaged_noise_sits_where_the_average_type_puts_it(average_type, expected_db):
    """The noise bins of 100 averaged sweeps on each scale against the closed forms for an
    exponentially distributed power, relative to the floor (DANL + 10 log RBW). Each scale's
    statistic across bins is the unbiased one: mean dB, mean power, mean voltage."""
    e = emulator(noise=True)
    e.handle(f":TRAC1:TYPE AVER;:SENS:AVER:COUN 100;:SENS:AVER:TYPE {average_type}")
    e.handle(":INIT:IMM")
    assert ask(e, "*OPC?") == "1"
    noise_dbm = trace(e)[NOISE_BINS]
    mean_over_bins_dbm = {
        "LOG": np.mean(noise_dbm),
        "RMS": 10 * np.log10(np.mean(10 ** (noise_dbm / 10))),
        "SCALar": 20 * np.log10(np.mean(10 ** (noise_dbm / 20))),
    }[average_type]
    assert abs(mean_over_bins_dbm - FLOOR_DBM - expected_db) < 0.2, (average_type, mean_over_bins_dbm)
    assert ask(e, ":SYST:ERR?") == '+0,"No error"'


def test_unmodelled_modes_and_measurements_answer_as_not_installed_and_the_message_goes_on():
    """One message: another mode, another measurement (set and queried), another trace, then a
    query that is answered; each refusal queues what the instrument would, in order."""
    e = emulator(noise=False)
    reply = e.handle(":INST:SEL PNOISE;:CONF:ACP;:READ:LPL1?;:READ:SAN2?;:INST:SEL?;*IDN?").decode()
    assert reply.split(";")[0] == "SA" and reply.split(";")[1].startswith("Keysight Technologies,N9030B,")
    assert ask(e, ":SYST:ERR:ALL?") == ('-224,"Illegal parameter value;mode PNOISE is not installed",'
                                        '-113,"Undefined header;measurement ACP is not in :CONFigure:CATalog?",'
                                        '-113,"Undefined header;measurement LPL is not in :CONFigure:CATalog?",'
                                        '-114,"Header suffix out of range"')
    pairs = np.array([float(v) for v in ask(e, ":READ:SAN1?").split(",")]).reshape(-1, 2)
    np.testing.assert_allclose(pairs[:, 0], np.linspace(60.49e9, 60.51e9, 1001), rtol=1e-9)
    np.testing.assert_allclose(pairs[:, 1], trace(e), atol=1e-6)  # the same trace 1
