"""A client no one here wrote: QCoDeS's Keysight N9030B driver against ``raptar-twin
serve-analyzer`` over a real TCPIP SOCKET, built, configured through its parameters and read.

The oracles are independent of the SCPI path: the tone's level is the RF model's received power
at the server's poses (computed here, in-process), the noise floor the DANL + 10 log RBW with
the median of an exponential (-1.59 dB) for a single sweep, the frequency axis the settings.
"""

from __future__ import annotations

import math
from collections.abc import Iterator

import numpy as np
import pytest

qcodes = pytest.importorskip("qcodes", reason="QCoDeS is in the test extra; not installed here")
pyvisa = pytest.importorskip("pyvisa")

from qcodes.instrument_drivers.Keysight import KeysightN9030B  # noqa: E402
from qcodes.validators import Numbers  # noqa: E402

from raptar_twin.analyzer_limits import MIXER_BANDS_HZ  # noqa: E402
from raptar_twin.rf import RfConfig  # noqa: E402

from .conftest import serve_analyzer_process, standalone_tone_dbm  # noqa: E402

SEED = 0
CENTER_HZ, SPAN_HZ, POINTS, RBW_HZ, VBW_HZ = 60.5e9, 20e6, 1001, 1e6, 300e3
MEDIAN_OF_EXPONENTIAL_DB = 10 * math.log10(math.log(2.0))  # a single sweep's noise: -1.59 dB


@pytest.fixture(scope="module")
def served() -> Iterator[str]:
    with serve_analyzer_process(SEED) as resource:
        yield resource


@pytest.fixture
def pxa(served) -> Iterator[KeysightN9030B]:
    instrument = KeysightN9030B("virtual_pxa", served, timeout=5)
    try:
        yield instrument
    finally:
        instrument.close()


def expected_tone_dbm() -> float:
    return standalone_tone_dbm(SEED)


def tune_to_the_mixer(pxa: KeysightN9030B) -> None:
    """The tone is seen through the V-band mixer. The driver has no parameter for the input and
    caps frequencies at the RF input's option range, so the input is a plain write and the
    frequency validators are widened to the mixer band."""
    pxa.write(":SENS:FEED EMIX")
    pxa.write(":SENS:MIX:BAND V")
    low, high = MIXER_BANDS_HZ["V"]
    for parameter in (pxa.sa.center, pxa.sa.start, pxa.sa.stop):
        parameter.vals = Numbers(low, high)


def test_the_driver_builds_and_sees_the_spectrum_analyzer_mode(pxa):
    assert pxa.get_idn()["model"] == "N9030B"
    assert pxa.available_modes() == ("SA",)
    assert pxa.available_meas() == ("SAN",)
    assert "544" in pxa.options()
    assert hasattr(pxa, "sa") and not hasattr(pxa, "pn")  # no phase-noise mode is installed
    assert pxa.mode() == "SA" and pxa.measurement() == "SAN" and pxa.cont_meas() is False
    assert pxa.format() == "real64"
    assert pxa.ask(":FORM?") == "REAL,64" and pxa.ask(":FORM:BORD?") == "SWAP"
    assert pxa.ask(":SYST:ERR?") == '+0,"No error"'


def test_spectrum_trace_peak_and_axis_against_the_twin(pxa):
    tune_to_the_mixer(pxa)
    pxa.sa.center(CENTER_HZ)
    pxa.sa.span(SPAN_HZ)
    pxa.sa.npts(POINTS)
    pxa.sa.res_bw(RBW_HZ)
    pxa.sa.video_bw(VBW_HZ)
    assert (pxa.sa.center(), pxa.sa.span(), pxa.sa.npts()) == (CENTER_HZ, SPAN_HZ, POINTS)
    assert (pxa.sa.res_bw(), pxa.sa.video_bw()) == (RBW_HZ, VBW_HZ)
    trace_dbm = pxa.sa.trace()
    freqs_hz = pxa.sa.freq_axis()
    np.testing.assert_allclose(freqs_hz, np.linspace(CENTER_HZ - SPAN_HZ / 2, CENTER_HZ + SPAN_HZ / 2, POINTS),
                               rtol=0, atol=1.0)
    assert trace_dbm.shape == (POINTS,)
    peak = int(np.argmax(trace_dbm))
    assert abs(trace_dbm[peak] - expected_tone_dbm()) < 0.5, (trace_dbm[peak], expected_tone_dbm())
    assert abs(freqs_hz[peak] - RfConfig().freq_hz) <= RBW_HZ / 2
    floor = np.median(trace_dbm[np.abs(freqs_hz - CENTER_HZ) > 3 * RBW_HZ])
    expected_floor = RfConfig().danl_dbm_per_hz + 10 * math.log10(RBW_HZ) + MEDIAN_OF_EXPONENTIAL_DB
    assert abs(floor - expected_floor) < 0.5, (floor, expected_floor)
    assert pxa.ask(":SYST:ERR?") == '+0,"No error"'


def test_the_instrument_answers_pairs_whose_x_are_the_axis(pxa):
    """What the driver throws away: the frequencies of ``:READ:SAN1?`` are the settings' axis."""
    tune_to_the_mixer(pxa)
    pxa.sa.center(CENTER_HZ)
    pxa.sa.span(SPAN_HZ)
    pxa.sa.npts(11)
    pairs = np.array(pxa.visa_handle.query_binary_values(":FETC:SAN1?", datatype="d", is_big_endian=False))
    np.testing.assert_array_equal(pairs.reshape(-1, 2)[:, 0], np.linspace(60.49e9, 60.51e9, 11))


def test_input_and_sweep_settings_read_back_through_the_parameters(pxa):
    settings = {pxa.sa.mech_attenuation: 20, pxa.sa.preamp: "FULL", pxa.sa.preamp_enabled: True,
                pxa.sa.detector: "POS", pxa.sa.average_type: "RMS", pxa.sa.sweep_type: "fft",
                pxa.sa.auto_sweep_type_enabled: False, pxa.sa.auto_sweep_time_enabled: True}
    for parameter, value in settings.items():
        parameter(value)
    for parameter, value in settings.items():
        assert parameter() == value, parameter.name
    pxa.sa.auto_sweep_type_enabled(True)
    assert pxa.sa.sweep_type() == "sweep"  # auto picks swept at 3 MHz RBW
    pxa.sa.mech_attenuation(13)
    assert pxa.sa.mech_attenuation() == 14  # the attenuator's 2 dB step
    pxa.reset()
    assert (pxa.sa.mech_attenuation(), pxa.sa.preamp_enabled(), pxa.sa.average_type()) == (10, False, "LOG")
    assert pxa.ask(":SYST:ERR?") == '+0,"No error"'


def test_autotune_centers_the_tone(pxa):
    tune_to_the_mixer(pxa)
    pxa.sa.span(SPAN_HZ)
    pxa.sa.center(60.0e9)
    pxa.sa.autotune()
    assert pxa.sa.center() == RfConfig().freq_hz
    pxa.write(":SENS:FEED RF")  # nothing reaches the RF input: no peak, the center stays
    pxa.sa.autotune()
    assert pxa.sa.center() == RfConfig().freq_hz
    assert pxa.ask(":SYST:ERR?") == '+202,"No peak found"'


def test_an_unsupported_command_mid_conversation_queues_its_error_and_the_talk_goes_on(pxa):
    tune_to_the_mixer(pxa)
    pxa.sa.setup_swept_sa_sweep(60.49e9, 60.51e9, 101)  # mode SA, measurement SAN, start, stop, points
    pxa.write(":CONF:CHP")  # a measurement of the real SA mode the twin does not model
    assert pxa.ask(":SYST:ERR?") == '-113,"Undefined header;measurement CHP is not in :CONFigure:CATalog?"'
    with pytest.raises(ValueError):  # the driver's own validator: PNOISE is not in the catalog
        pxa.mode("PNOISE")
    pxa.write(":INST:SEL PNOISE")  # sent anyway
    assert pxa.ask(":SYST:ERR?") == '-224,"Illegal parameter value;mode PNOISE is not installed"'
    handle = pxa.visa_handle
    handle.timeout = 300  # ms: a failed query sends nothing, as the instrument
    with pytest.raises(pyvisa.errors.VisaIOError):
        handle.query(":READ:LPL1?")  # the phase-noise mode's log plot
    handle.timeout = 5000
    assert pxa.ask(":SYST:ERR?") == '-113,"Undefined header;measurement LPL is not in :CONFigure:CATalog?"'
    trace_dbm = pxa.sa.trace()  # the same connection goes on
    assert trace_dbm.shape == (101,) and abs(trace_dbm.max() - expected_tone_dbm()) < 0.5
    assert pxa.ask(":SYST:ERR?") == '+0,"No error"'
