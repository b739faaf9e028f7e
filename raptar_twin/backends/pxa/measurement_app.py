"""The Spectrum Analyzer mode of the virtual PXA as an application: what clients written against
Keysight's X-Series programming reference (QCoDeS's N9030B driver, a lab's own script) ask of it
besides the settings, i.e. the mode and measurement catalogs, the Swept SA measurement queries
(``:READ``/``:FETCh``/``:MEASure:SANalyzer<n>?``), start/stop tuning, Auto Tune and the options.

The instrument has one mode (SA, the Spectrum Analyzer mode) with one measurement (SAN, Swept
SA), and says so in ``:INSTrument:CATalog?`` and ``:CONFigure:CATalog?``. Anything else answers
as on an X-series where it is not installed: another mode is an illegal ``:INST:SEL`` parameter
(-224), another measurement's headers are not in the command tree (-113, naming it); the query
sends no reply, the error waits in ``:SYST:ERR?`` and the connection goes on.
"""

from __future__ import annotations

import re

import numpy as np

from raptar_twin.analyzer_limits import SPAN_RANGE_HZ
from raptar_twin.backends.pxa.instrument_state import OPTIONS, tunable_range_hz
from raptar_twin.backends.pxa.scpi_syntax import (
    ScpiError,
    bool_arg,
    enum_arg,
    format_nr3,
    parse_number_arg,
)
from raptar_twin.backends.pxa.status_model import StatusModel
from raptar_twin.backends.pxa.sweep import Sweeper
from raptar_twin.backends.pxa.trace_encoding import encode_trace
from raptar_twin.rf.noise import dbm_to_mw, noise_floor_dbm

#: ``:INSTrument:CATalog?`` entries: mode name and its number (``INST:NSEL``), as the X-series lists them.
MODES = {"SA": 1}
#: ``:CONFigure:CATalog?``: the measurements of the Spectrum Analyzer mode the twin models.
MEASUREMENTS = ("SAN",)
#: Other X-series modes a client may ask for: refused as not installed (the twin models none).
OTHER_MODES = ("PNOISE", "BASIC", "NFIGURE", "EMI", "VSA", "WCDMA", "LTEAFDD", "NR5G", "SCPILC", "RTSA")
#: An Auto Tune peak must stand this far above the noise floor (the default peak excursion).
PEAK_EXCURSION_DB = 6.0
_MEAS_HEADER = re.compile(r"^:(CONF|CONFIGURE|READ|FETC|FETCH|MEAS|MEASURE):([A-Z]+?)(\d*)$")


def _quoted_catalog(entries: list[str]) -> str:
    # One quoted string, entries separated by ", " as QCoDeS's simulated N9030B answers and its
    # driver parses (it splits on "," and drops the character after each one).
    return '"' + ", ".join(entries) + '"'


class SpectrumAnalyzerApp:
    """Handlers ``(arg, query)`` / ``(suffix, arg, query)`` of the mode-level commands."""

    def __init__(self, sweeper: Sweeper, status: StatusModel) -> None:
        self.sweeper, self.status = sweeper, status
        self._select_mode = enum_arg(tuple(MODES) + OTHER_MODES)
        self._sweep_type = enum_arg(("FFT", "SWEep"))

    # --- modes, measurements, options ------------------------------------------------------------
    def options(self, arg: str, query: bool) -> str:
        return '"' + ",".join(OPTIONS) + '"'

    def instrument_catalog(self, arg: str, query: bool) -> str:
        return _quoted_catalog([f"{name} {number}" for name, number in MODES.items()])

    def instrument_select(self, arg: str, query: bool) -> str | None:
        if query:
            return "SA"
        mode = self._select_mode(arg)
        if mode not in MODES:
            raise ScpiError(-224, f"Illegal parameter value;mode {mode} is not installed")
        return None

    def configure_catalog(self, arg: str, query: bool) -> str:
        return _quoted_catalog(list(MEASUREMENTS))

    def configure_query(self, arg: str, query: bool) -> str:
        return MEASUREMENTS[0]

    def configure_swept_sa(self, arg: str, query: bool) -> None:
        """Select the Swept SA measurement (the only one, so the settings stay) and restart it."""
        self.sweeper.materialize()
        if self.sweeper.state.continuous:
            self.sweeper.start_sequence()

    def unmatched_header(self, head: str) -> ScpiError:
        """The error for a header outside the command tree; a measurement not in the catalog is
        named, so a client sees why its ``:CONF:CHP`` or ``:READ:LPL1?`` was refused."""
        m = _MEAS_HEADER.match(head.rstrip("?"))
        if m and m.group(2) not in ("CAT", "CATALOG", "SAN", "SANALYZER"):
            return ScpiError(-113, f"Undefined header;measurement {m.group(2)} is not in :CONFigure:CATalog?")
        return ScpiError(-113, "Undefined header")

    # --- the Swept SA measurement results ------------------------------------------------------
    def _pairs(self) -> bytes | str:
        """Trace 1 as frequency, amplitude pairs in the ``:FORMat`` format (the n=1 result)."""
        s = self.sweeper
        pairs = np.column_stack([s.frequencies_hz(), 10.0 * np.log10(s.trace_mw)]).ravel()
        return encode_trace(pairs.tolist(), s.state.data_format, s.state.byte_order)

    def read(self, n: int, arg: str, query: bool) -> bytes | str:
        self.sweeper.measure()
        return self._pairs()

    def fetch(self, n: int, arg: str, query: bool) -> bytes | str:
        """The data of the current measurement, no new sweep (what the trace holds now)."""
        self.sweeper.materialize()
        return self._pairs()

    # --- frequency -------------------------------------------------------------------------------
    def _edges_hz(self) -> tuple[float, float]:
        s = self.sweeper.state
        return s.center_hz - s.span_hz / 2, s.center_hz + s.span_hz / 2

    def _tune(self, start_hz: float, stop_hz: float) -> None:
        """Set the sweep from its edges: each clipped to the selected input's range (-222), the
        span at least the minimum span (the other edge moves)."""
        low, high = tunable_range_hz(self.sweeper.state)
        clipped = (min(max(start_hz, low), high), min(max(stop_hz, low), high))
        if clipped != (start_hz, stop_hz):
            self.status.push_error(-222, "Data out of range")
        start_hz, stop_hz = clipped
        s = self.sweeper.state
        self.sweeper.materialize()
        s.center_hz, s.span_hz = (start_hz + stop_hz) / 2, max(stop_hz - start_hz, SPAN_RANGE_HZ[0])
        self.sweeper.settings_changed(True)

    def start(self, arg: str, query: bool) -> str | None:
        """Start frequency; the stop stays (pushed up if the start passes it)."""
        start_hz, stop_hz = self._edges_hz()
        if query:
            return format_nr3(start_hz)
        start_hz = parse_number_arg(arg)
        self._tune(start_hz, max(stop_hz, start_hz + SPAN_RANGE_HZ[0]))
        return None

    def stop(self, arg: str, query: bool) -> str | None:
        """Stop frequency; the start stays (pushed down if the stop passes it)."""
        start_hz, stop_hz = self._edges_hz()
        if query:
            return format_nr3(stop_hz)
        stop_hz = parse_number_arg(arg)
        self._tune(min(start_hz, stop_hz - SPAN_RANGE_HZ[0]), stop_hz)
        return None

    def auto_tune(self, arg: str, query: bool) -> None:
        """Auto Tune: center the strongest signal the selected input reaches, span kept; none
        standing the peak excursion above the noise floor: +202 "No peak found", nothing moves."""
        sw = self.sweeper
        cfg, s = sw.model.config, sw.state
        low, high = tunable_range_hz(s)
        tone_mw = float(sw.signal_trace_mw(np.array([cfg.freq_hz]))[0]) if low <= cfg.freq_hz <= high else 0.0
        floor_mw = float(dbm_to_mw(noise_floor_dbm(cfg.danl_dbm_per_hz, s.rbw_hz)))
        if tone_mw < floor_mw * 10 ** (PEAK_EXCURSION_DB / 10):
            raise ScpiError(202, "No peak found")
        sw.materialize()
        s.center_hz = float(cfg.freq_hz)
        sw.settings_changed(True)

    # --- sweep type and sweep time coupling ------------------------------------------------------
    def sweep_type(self, arg: str, query: bool) -> str | None:
        if query:
            return self.sweeper.sweep_type()
        choice = self._sweep_type(arg)
        s = self.sweeper.state
        s.sweep_type, s.sweep_type_auto = choice, False  # a manual choice turns auto off
        return None

    def sweep_type_auto(self, arg: str, query: bool) -> str | None:
        s = self.sweeper.state
        if query:
            return "1" if s.sweep_type_auto else "0"
        s.sweep_type_auto = bool_arg(arg)
        return None

    def sweep_time_auto(self, arg: str, query: bool) -> str | None:
        if query:
            return "1"
        if not bool_arg(arg):
            raise ScpiError(-221, "Settings conflict;sweep time is auto-coupled in the virtual PXA")
        return None
