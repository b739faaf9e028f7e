"""The pyvisa-sim description answers QCoDeS's N9030B driver as the virtual PXA does, where
pyvisa-sim can express it: the driver builds against both, and every query it sends outside the
Swept SA results (a binary block the simulator cannot hold) gets the same answer from each,
at preset and after the same settings."""

from __future__ import annotations

import shutil
from collections.abc import Iterator
from pathlib import Path

import pytest

import raptar_twin.backends.pxa

pytest.importorskip("qcodes", reason="QCoDeS is in the test extra; not installed here")

from qcodes.instrument_drivers.Keysight import KeysightN9030B  # noqa: E402

from raptar_twin.backends.pxa.driver import SIM_RESOURCE  # noqa: E402
from raptar_twin.backends.pxa.emulator import standalone_emulator  # noqa: E402
from raptar_twin.backends.pxa.server import serve_analyzer  # noqa: E402

SIM_FILE = Path(raptar_twin.backends.pxa.__file__).parent / "sims" / "pxa.yaml"
SIM_ADDRESS = SIM_RESOURCE.removesuffix("@sim")
# What the driver asks in its constructor and its parameters' getters (QCoDeS's spellings).
QUERIES = ["*OPT?", ":INSTrument:CATalog?", ":CONFigure:CATalog?", ":INSTrument:SELect?", ":CONFigure?",
           ":INITiate:CONTinuous?", ":SENS:POW:ATT?", ":SENS:POW:GAIN:BAND?", ":SENS:POW:GAIN:STAT?",
           ":SENS:DET:TRAC?", ":SENS:AVER:TYPE?", ":SENSe:SWEep:TYPE?", ":SENSe:SWEep:TYPE:AUTO?",
           ":SENSe:SWEep:TIME:AUTO?", ":SENSe:SWEep:POINts?", ":SENS:BAND:RES?", ":SENS:BAND:VID?",
           ":SENSe:FREQuency:STARt?", ":SENSe:FREQuency:STOP?", ":SENSe:FREQuency:CENTer?",
           ":SENSe:FREQuency:SPAN?", ":SYST:ERR?"]
# Settings the simulator holds independently (start/stop do not follow center/span there).
SETTINGS = {"mech_attenuation": 20, "preamp": "FULL", "preamp_enabled": True, "detector": "POS",
            "average_type": "SCAL", "sweep_type": "fft", "auto_sweep_type_enabled": False,
            "npts": 501, "res_bw": 300e3, "video_bw": 100e3}


def _same(a: str, b: str) -> bool:
    """Equal answers: the same number (the simulator writes NR3 with a 2-digit exponent), else
    the same text."""
    try:
        return float(a) == float(b)
    except ValueError:
        return a == b


@pytest.fixture
def both(tmp_path) -> Iterator[tuple[KeysightN9030B, KeysightN9030B]]:
    # pyvisa keeps one simulated instrument per description path for the whole process, so a copy
    # of the shipped description gives this test a simulator at preset (other tests set theirs).
    description = tmp_path / "pxa.yaml"
    shutil.copyfile(SIM_FILE, description)
    server = serve_analyzer(standalone_emulator(0))
    try:
        emulated = KeysightN9030B("emulated_pxa", server.resource_string, timeout=5)
        try:
            simulated = KeysightN9030B("simulated_pxa", SIM_ADDRESS, visalib=f"{description}@sim", timeout=5)
            try:
                yield emulated, simulated
            finally:
                simulated.close()
        finally:
            emulated.close()
    finally:
        server.close()


def _answers(pxa: KeysightN9030B) -> dict[str, str]:
    return {q: pxa.ask(q) for q in QUERIES}


def test_the_driver_builds_against_the_description_as_against_the_emulator(both):
    emulated, simulated = both
    for pxa in both:
        assert pxa.available_modes() == ("SA",) and pxa.available_meas() == ("SAN",)
        assert hasattr(pxa, "sa") and not hasattr(pxa, "pn")
    a, b = _answers(emulated), _answers(simulated)
    assert [q for q in QUERIES if not _same(a[q], b[q])] == [], (a, b)


def test_settings_read_back_the_same_from_both(both):
    for pxa in both:
        for name, value in SETTINGS.items():
            pxa.sa.parameters[name](value)
    emulated, simulated = both
    for name, value in SETTINGS.items():
        assert emulated.sa.parameters[name]() == simulated.sa.parameters[name]() == value, name
    a, b = _answers(emulated), _answers(simulated)
    assert [q for q in QUERIES if not _same(a[q], b[q])] == [], (a, b)


def test_the_documented_pyvisa_sim_file_spelling_builds_the_driver():
    """docs/own-code.md's spelling: the description named as a package resource."""
    pxa = KeysightN9030B("documented_sim_pxa", SIM_ADDRESS, pyvisa_sim_file="raptar_twin.backends.pxa:sims/pxa.yaml")
    try:
        assert pxa.available_modes() == ("SA",) and pxa.options() == ("544", "EXM", "P44")
    finally:
        pxa.close()
