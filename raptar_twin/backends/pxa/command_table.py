"""The SCPI command table of the virtual PXA: which header maps to which handler, in which form.

Every header is in manual notation, as ``docs/scpi.md`` lists it (the conformance test compares
the two, form included). A handler answers ``handler(arg, query)``, or ``handler(suffix, arg,
query)`` when ``per_suffix``; the table refuses a form the header does not have before the
handler runs (-113, or the command's own refusal). The instrument settings are one row each in
``SETTINGS``: the state field, the argument validator, the reply format and the valid range.
"""

from __future__ import annotations

import functools
import math
import re
from collections.abc import Callable
from dataclasses import dataclass
from typing import Protocol

from raptar_twin.analyzer_limits import (
    CENTER_RANGE_HZ,
    HOLD_COUNT_RANGE,
    MIXER_BANDS_HZ,
    RBW_RANGE_HZ,
    REFERENCE_LEVEL_RANGE_DBM,
    SPAN_RANGE_HZ,
    SWEEP_POINTS_RANGE,
    VBW_RANGE_HZ,
)
from raptar_twin.backends.pxa.markers import MARKERS, Markers
from raptar_twin.backends.pxa.measurement_app import SpectrumAnalyzerApp
from raptar_twin.backends.pxa.scpi_syntax import (
    ScpiError,
    bool_arg,
    compile_header,
    data_format_arg,
    enum_arg,
    format_bool,
    format_data_format,
    format_nr1,
    format_nr3,
    parse_number_arg,
    undefined_header,
)
from raptar_twin.backends.pxa.status_model import StatusModel

ATTENUATION_RANGE_DB = (0, 70)  # mechanical attenuator
ATTENUATION_STEP_DB = 2  # the PXA's mechanical attenuator step


def attenuation_arg(arg: str) -> float:
    """Attenuation (dB), quantized to the attenuator's 2 dB step (halves round up)."""
    return ATTENUATION_STEP_DB * math.floor(parse_number_arg(arg) / ATTENUATION_STEP_DB + 0.5)


#: The forms of docs/scpi.md: both, query only, command with a parameter, command without one.
FORMS = ("set/query", "query", "set", "event")
Reply = bytes | str | None


@dataclass(frozen=True)
class ScpiCommand:
    """One supported header in manual notation (as ``docs/scpi.md`` lists it) and its handler."""

    header: str
    handler: Callable[..., Reply]
    form: str = "set/query"
    suffixes: tuple[int, int] = (1, 1)  # valid numeric suffixes of the '<n>' node (none = 1)
    per_suffix: bool = False
    #: The error the header used in the form it lacks raises (None: -113 "Undefined header").
    wrong_form: Callable[[], ScpiError] | None = None

    def __post_init__(self) -> None:
        if self.form not in FORMS:
            raise ValueError(f"{self.header}: form {self.form!r} is not one of {FORMS}")

    def allows(self, query: bool) -> bool:
        return self.form in ("set/query", "query") if query else self.form != "query"


@dataclass(frozen=True)
class SettingParam:
    """An instrument setting: the ``InstrumentState`` field, its validator and reply format."""

    attr: str
    parse: Callable[[str], object]
    fmt: Callable[[object], str]
    low: float | None = None
    high: float | None = None
    regrid: bool = False  # changing it re-grids the trace (clears it)


SETTINGS: dict[str, SettingParam] = {
    "[:SENSe]:FREQuency:CENTer": SettingParam("center_hz", parse_number_arg, format_nr3, *CENTER_RANGE_HZ, True),
    "[:SENSe]:FREQuency:SPAN": SettingParam("span_hz", parse_number_arg, format_nr3, *SPAN_RANGE_HZ, True),
    "[:SENSe]:BANDwidth|BWIDth[:RESolution]": SettingParam("rbw_hz", parse_number_arg, format_nr3, *RBW_RANGE_HZ),
    "[:SENSe]:BANDwidth|BWIDth:VIDeo": SettingParam("vbw_hz", parse_number_arg, format_nr3, *VBW_RANGE_HZ),
    "[:SENSe]:DETector:TRACe<n>": SettingParam("detector", enum_arg(("AVERage", "NEGative", "NORMal", "POSitive",
                                                                     "SAMPle", "QPEak", "EAVerage", "RAVerage")), str),
    ":TRACe<n>:TYPE": SettingParam("trace_type", enum_arg(("WRITe", "AVERage", "MAXHold", "MINHold")), str),
    "[:SENSe]:SWEep:POINts": SettingParam("sweep_points", parse_number_arg, format_nr1, *SWEEP_POINTS_RANGE, True),
    "[:SENSe]:AVERage:COUNt": SettingParam("hold_count", parse_number_arg, format_nr1, *HOLD_COUNT_RANGE),
    ":DISPlay:WINDow<n>:TRACe:Y[:SCALe]:RLEVel": SettingParam("reference_level_dbm", parse_number_arg, format_nr3,
                                                               *REFERENCE_LEVEL_RANGE_DBM),
    ":FORMat[:TRACe][:DATA]": SettingParam("data_format", data_format_arg, format_data_format),
    ":FORMat:BORDer": SettingParam("byte_order", enum_arg(("NORMal", "SWAPped")), str),
    "[:SENSe]:FEED": SettingParam("input_port", enum_arg(("RF", "EMIXer")), str),
    "[:SENSe]:MIXer:BAND": SettingParam("mixer_band", enum_arg(tuple(MIXER_BANDS_HZ)), str),
    ":INITiate:CONTinuous": SettingParam("continuous", bool_arg, format_bool),
    # The external mixer, where the tone is, is fed before the attenuator and the preamplifier:
    # they are stored and read back but do not change the trace.
    "[:SENSe]:POWer[:RF]:ATTenuation": SettingParam("attenuation_db", attenuation_arg, format_nr1,
                                                    *ATTENUATION_RANGE_DB),
    "[:SENSe]:POWer[:RF]:GAIN[:STATe]": SettingParam("preamp_on", bool_arg, format_bool),
    "[:SENSe]:POWer[:RF]:GAIN:BAND": SettingParam("preamp_band", enum_arg(("LOW", "FULL")), str),
    "[:SENSe]:AVERage:TYPE": SettingParam("average_type", enum_arg(("LOG", "RMS", "SCALar")), str),
}
INT_ATTRS = {"sweep_points", "hold_count", "attenuation_db"}
TRANSFER_ATTRS = {"data_format", "byte_order"}  # how traces are sent, not how they are measured


class Instrument(Protocol):
    """What the table binds to: the parts of the virtual PXA and its own handlers."""

    status: StatusModel
    markers: Markers
    app: SpectrumAnalyzerApp

    def identify(self, arg: str, query: bool) -> str: ...
    def preset(self, arg: str = "", query: bool = False) -> None: ...
    def abort(self, arg: str, query: bool) -> None: ...
    def initiate(self, arg: str, query: bool) -> None: ...
    def sweep_time(self, arg: str, query: bool) -> str: ...
    def clear_trace(self, arg: str, query: bool) -> None: ...
    def trace_data(self, arg: str, query: bool) -> bytes | str: ...
    def set_or_query(self, spec: SettingParam, arg: str, query: bool) -> str | None: ...


def build_commands(pxa: Instrument) -> list[ScpiCommand]:
    """The commands of one virtual PXA, bound to its parts."""
    status, markers, markers_n = pxa.status, pxa.markers, (1, MARKERS)
    sweep_time_is_coupled = functools.partial(
        ScpiError, -221, "Settings conflict;sweep time is auto-coupled in the virtual PXA")
    commands = [
        ScpiCommand("*IDN", pxa.identify, "query"),
        ScpiCommand("*RST", pxa.preset, "event"),
        ScpiCommand("*CLS", status.cls, "event"),
        ScpiCommand("*OPC", status.opc),
        ScpiCommand("*WAI", status.wai, "event"),
        ScpiCommand("*ESR", status.esr_query, "query"),
        ScpiCommand("*ESE", status.ese_cmd),
        ScpiCommand("*SRE", status.sre_cmd),
        ScpiCommand("*STB", status.stb_query, "query"),
        ScpiCommand(":ABORt", pxa.abort, "event"),
        ScpiCommand(":SYSTem:ERRor[:NEXT]", status.next_error, "query"),
        ScpiCommand(":SYSTem:ERRor:ALL", status.all_errors, "query"),
        ScpiCommand(":INITiate[:IMMediate]", pxa.initiate, "event"),
        ScpiCommand(":INITiate:RESTart", pxa.initiate, "event"),
        ScpiCommand("[:SENSe]:SWEep:TIME", pxa.sweep_time, "query", wrong_form=sweep_time_is_coupled),
        ScpiCommand(":TRACe:CLEar", pxa.clear_trace, "set"),
        ScpiCommand(":TRACe[:DATA]", pxa.trace_data, "query"),
        ScpiCommand(":CALCulate:MARKer<n>:MAXimum", markers.peak_search, "event", markers_n, True),
        ScpiCommand(":CALCulate:MARKer<n>:MAXimum:NEXT", markers.next_peak, "event", markers_n, True),
        ScpiCommand(":CALCulate:MARKer<n>:X", markers.x, "set/query", markers_n, True),
        ScpiCommand(":CALCulate:MARKer<n>:Y", markers.y, "query", markers_n, True),
        ScpiCommand(":CALCulate:MARKer<n>:STATe", markers.marker_state, "set/query", markers_n, True),
        ScpiCommand(":CALCulate:MARKer<n>:MODE", markers.mode, "set/query", markers_n, True),
        ScpiCommand(":CALCulate:MARKer<n>:TRACe", markers.trace, "set/query", markers_n, True),
        ScpiCommand(":CALCulate:MARKer:AOFF", markers.all_off, "event"),
    ]
    commands += _application_commands(pxa.app)
    commands += [ScpiCommand(header, functools.partial(pxa.set_or_query, spec))
                 for header, spec in SETTINGS.items()]
    return commands


def _application_commands(app: SpectrumAnalyzerApp) -> list[ScpiCommand]:
    """The Spectrum Analyzer mode's catalogs, Swept SA results, tuning and coupling switches."""
    trace_1 = (1, 1)  # only trace 1 is modeled: n = 2..6 (other traces) is out of range
    return [
        ScpiCommand("*OPT", app.options, "query"),
        ScpiCommand(":INSTrument:CATalog", app.instrument_catalog, "query"),
        ScpiCommand(":INSTrument[:SELect]", app.instrument_select),
        ScpiCommand(":CONFigure:CATalog", app.configure_catalog, "query"),
        ScpiCommand(":CONFigure", app.configure_query, "query"),
        ScpiCommand(":CONFigure:SANalyzer", app.configure_swept_sa, "event"),
        ScpiCommand(":READ:SANalyzer<n>", app.read, "query", trace_1, True),
        ScpiCommand(":FETCh:SANalyzer<n>", app.fetch, "query", trace_1, True),
        ScpiCommand(":MEASure:SANalyzer<n>", app.read, "query", trace_1, True),
        ScpiCommand("[:SENSe]:FREQuency:STARt", app.start),
        ScpiCommand("[:SENSe]:FREQuency:STOP", app.stop),
        ScpiCommand("[:SENSe]:FREQuency:TUNE:IMMediate", app.auto_tune, "event"),
        ScpiCommand("[:SENSe]:SWEep:TYPE", app.sweep_type),
        ScpiCommand("[:SENSe]:SWEep:TYPE:AUTO", app.sweep_type_auto),
        ScpiCommand("[:SENSe]:SWEep:TIME:AUTO", app.sweep_time_auto),
    ]


class CommandTable:
    """The compiled headers, matched in table order; ``unmatched`` names the error of a header
    that is in none of them."""

    def __init__(self, commands: list[ScpiCommand],
                 unmatched: Callable[[str], ScpiError] | None = None) -> None:
        self._table = [(compile_header(c.header), c) for c in commands]
        self._unmatched = unmatched or (lambda head: undefined_header())

    @property
    def commands(self) -> tuple[ScpiCommand, ...]:
        return tuple(c for _, c in self._table)

    def commands_for(self, header: str) -> list[ScpiCommand]:
        """The commands an absolute header (no '?', no argument) resolves to (one, or none)."""
        return [c for rx, c in self._table if rx.match(header.strip().upper())]

    def run(self, head: str, arg: str) -> Reply:
        """Run one absolute header (upper case, '?' for a query) with its argument."""
        query = head.endswith("?")
        if query:
            head = head[:-1]
        match: re.Match[str] | None = None
        for rx, command in self._table:
            match = rx.match(head)
            if match:
                break
        else:
            raise self._unmatched(head)
        n = next((int(g) for g in match.groups() if g), 1)
        if not command.suffixes[0] <= n <= command.suffixes[1]:
            raise ScpiError(-114, "Header suffix out of range")
        if not command.allows(query):
            raise (command.wrong_form or undefined_header)()
        return command.handler(n, arg, query) if command.per_suffix else command.handler(arg, query)
