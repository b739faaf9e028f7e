"""The settings state of the virtual PXA, at its X-series preset values (``*RST``), and the
hardware it models: an N9030B with frequency option 544 and external mixing (option EXM)."""

from __future__ import annotations

from dataclasses import dataclass

from raptar_twin.analyzer_limits import CENTER_RANGE_HZ, MIXER_BANDS_HZ

#: ``*OPT?``: frequency range 544 (3 Hz to 44 GHz on the RF input), external mixing (the WR-15
#: mixer the tone is seen through) and the 44 GHz preamplifier the ``:POW:GAIN`` commands switch.
OPTIONS = ("544", "EXM", "P44")
RF_INPUT_MAX_HZ = 44e9  # option 544; beyond it only the external mixer input tunes


@dataclass
class InstrumentState:
    """Mutable on purpose: the SCPI setting commands write it one field at a time."""

    center_hz: float = 13.255e9  # X-series preset values
    span_hz: float = 26.49e9
    rbw_hz: float = 3e6
    vbw_hz: float = 3e6
    detector: str = "NORM"
    trace_type: str = "WRIT"
    sweep_points: int = 1001
    reference_level_dbm: float = 0.0
    data_format: str = "ASC"
    byte_order: str = "NORM"
    input_port: str = "RF"
    mixer_band: str = "V"
    hold_count: int = 100
    continuous: bool = True
    attenuation_db: int = 10  # mechanical attenuator, coupled to the 0 dBm reference level
    preamp_on: bool = False
    preamp_band: str = "LOW"
    average_type: str = "LOG"
    sweep_type_auto: bool = True
    sweep_type: str = "SWE"  # the manual choice; with auto on the RBW decides (sweep.py)


def tunable_range_hz(state: InstrumentState) -> tuple[float, float]:
    """Where the selected input tunes: the mixer's waveguide band with ``:FEED EMIX``, else the
    RF input's range."""
    if state.input_port == "EMIX":
        return MIXER_BANDS_HZ[state.mixer_band]
    return CENTER_RANGE_HZ[0], RF_INPUT_MAX_HZ
