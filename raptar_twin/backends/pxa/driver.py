"""SCPI driver for the Keysight PXA N9030B / N9040B (the only module that imports pyvisa).

One driver for the real instrument, the virtual PXA (``TCPIP0::127.0.0.1::PORT::SOCKET``) and
the pyvisa-sim description (any resource ending in ``@sim``, e.g. :data:`SIM_RESOURCE`).

Settings are declarative (pymeasure style): a :class:`ScpiSetting` descriptor holds the exact
get/set commands, a validator and a response parser, so ``pxa.center_hz = 60.5e9`` validates then
writes ``:SENS:FREQ:CENT 60500000000``, and ``pxa.center_hz`` queries and parses the answer.
Every failure the instrument can cause is an :class:`InstrumentError`: VISA timeouts (raised within
the configured timeout), SYST:ERR? entries after configuring, unparseable answers and malformed
traces (never a wrong number). After a timeout the link is out of step (a late answer could be read
as the next one), so the driver refuses further I/O until it is reopened.

Acquisition (Algorithm 2, single-sweep mode): ``:TRAC:CLE TRACE1`` (restart MAX HOLD),
``:INIT:IMM`` (a sequence of ``:AVER:COUN`` sweeps covering the dwell, at most 10000),
``:SYST:ERR?`` (sync point: the trigger was processed and accepted), dwell on the caller's clock,
``*OPC?`` (sequence done), ``:TRAC:DATA? TRACE1``, then P_rx = trace peak (or the point at fc) —
see :func:`analyzer_types.analyze_trace`. :meth:`PxaAnalyzer.acquire_converged` instead reads
the held trace while the sequence runs and stops it (``:ABOR``) once P_rx has stopped growing. With ``AnalyzerSettings.power_from = "marker"`` P_rx and
its frequency come from marker 1 instead (``:CALC:MARK1:MAX``, ``:CALC:MARK1:X?``, ``:CALC:MARK1:Y?``,
as the lab's manual scripts read it); the trace is still fetched, for the noise floor and the record.

Every exchange is logged at DEBUG (``RESOURCE << COMMAND``, ``RESOURCE << QUERY >> 'ANSWER'``,
long answers cut to :data:`LOG_ANSWER_CHARS` with their length, a binary trace as its value
count): the trace of a lab day, to read afterwards with ``--log-file``.
"""

from __future__ import annotations

import importlib.resources
import logging
import math
from collections.abc import Callable

import numpy as np
import pyvisa
from pyvisa import constants
from pyvisa.errors import VisaIOError

from raptar_twin.analyzer_limits import (
    BYTE_ORDERS,
    CENTER_RANGE_HZ,
    DATA_FORMATS,
    DETECTORS,
    HOLD_COUNT_RANGE,
    INPUT_PORTS,
    MIXER_BANDS_HZ,
    RBW_RANGE_HZ,
    REFERENCE_LEVEL_RANGE_DBM,
    SPAN_RANGE_HZ,
    SWEEP_POINTS_RANGE,
    TRACE_TYPES,
    VBW_RANGE_HZ,
)
from raptar_twin.backends.protocols import Clock
from raptar_twin.backends.pxa.scpi import (
    PLAUSIBLE_TRACE_DBM,
    POWER_EXTRACTIONS,
    Acquisition,
    AnalyzerSettings,
    ConvergedDwell,
    analyze_trace,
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
)
from raptar_twin.errors import AnalyzerSettingError, InstrumentError

log = logging.getLogger(__name__)

SIM_SUFFIX = "@sim"
SIM_RESOURCE = "TCPIP0::pxa.sim::5025::SOCKET@sim"  # pyvisa-sim: well-behaved PXA
SIM_MALFORMED_RESOURCE = "TCPIP0::pxa-malformed.sim::5025::SOCKET@sim"  # answers a corrupt trace
SUPPORTED_MODELS = ("N9030A", "N9030B", "N9040B")
MAX_ERROR_QUEUE_READS = 64
#: Longest answer the DEBUG exchange trace shows whole (an ASCII trace is cut, with its length).
LOG_ANSWER_CHARS = 200

Observer = Callable[[str, "str | None"], None]


def sim_yaml_path() -> str:
    """Path of the packaged pyvisa-sim description."""
    return str(importlib.resources.files("raptar_twin.backends.pxa") / "sims" / "pxa.yaml")


def _one_line(exc: BaseException) -> str:
    """pyvisa's message on one line (a missing backend's advice spans several)."""
    return " ".join(str(exc).split()) or type(exc).__name__


class ScpiSetting:
    """Declarative instrument setting: exact SCPI get/set templates, validator, response parser."""

    def __init__(self, get_cmd: str, set_cmd: str | None, parse: Callable[[str], object],
                 validator: Callable[[object], object] | None = None,
                 fmt: Callable[[object], str] = format_number, doc: str = "") -> None:
        self.get_cmd, self.set_cmd, self.parse = get_cmd, set_cmd, parse
        self.validator, self.fmt = validator, fmt
        self.__doc__ = doc
        self.name = ""

    def __set_name__(self, owner, name: str) -> None:
        self.name = name

    @property
    def read_only(self) -> bool:
        return self.set_cmd is None

    def set_command(self, value: object) -> str:
        """The exact command that sets ``value`` (validated; raises AnalyzerSettingError naming the setting)."""
        if self.set_cmd is None:
            raise AttributeError(f"{self.name} is read-only")
        try:
            clean = self.validator(value) if self.validator else value
        except ValueError as exc:
            raise AnalyzerSettingError(f"{self.name}: {exc}") from None
        return self.set_cmd.format(self.fmt(clean))

    def __get__(self, obj, objtype=None):
        if obj is None:
            return self
        return obj._query_parsed(self.get_cmd, self.parse, self.name)

    def __set__(self, obj, value) -> None:
        obj._write(self.set_command(value))


def _shown(response: str) -> str:
    """An answer as the exchange trace shows it: quoted, long ones cut with their length."""
    text = response.rstrip("\n")
    if len(text) <= LOG_ANSWER_CHARS:
        return repr(text)
    return f"{text[:LOG_ANSWER_CHARS]!r}... ({len(text)} characters)"


def _fmt_token(value: object) -> str:
    return str(value)


def _fmt_bool(value: object) -> str:
    return "1" if value else "0"


class PxaAnalyzer:
    """Keysight X-series PXA as a :class:`~raptar_twin.backends.protocols.SpectrumAnalyzer`.

    ``resource``: any VISA resource string; a trailing ``@sim`` selects pyvisa-sim with the packaged
    description. ``power_extraction``: "peak" (largest trace point) or "center" (point nearest fc).
    ``observer(command, response)`` sees every exchange (response None for writes), e.g. for
    diagnostics logs or exact-protocol tests.
    """

    center_hz = ScpiSetting(":SENS:FREQ:CENT?", ":SENS:FREQ:CENT {}", parse_number,
                            strict_range(*CENTER_RANGE_HZ, unit="Hz"), doc="Center frequency (Hz).")
    span_hz = ScpiSetting(":SENS:FREQ:SPAN?", ":SENS:FREQ:SPAN {}", parse_number,
                          strict_range(*SPAN_RANGE_HZ, unit="Hz"), doc="Frequency span (Hz).")
    rbw_hz = ScpiSetting(":SENS:BAND:RES?", ":SENS:BAND:RES {}", parse_number,
                         strict_range(*RBW_RANGE_HZ, unit="Hz"), doc="Resolution bandwidth (Hz).")
    vbw_hz = ScpiSetting(":SENS:BAND:VID?", ":SENS:BAND:VID {}", parse_number,
                         strict_range(*VBW_RANGE_HZ, unit="Hz"), doc="Video bandwidth (Hz).")
    detector = ScpiSetting(":SENS:DET:TRAC1?", ":SENS:DET:TRAC1 {}", parse_token,
                           strict_discrete_set(DETECTORS), _fmt_token, doc="Trace 1 detector.")
    trace_type = ScpiSetting(":TRAC1:TYPE?", ":TRAC1:TYPE {}", parse_token,
                             strict_discrete_set(TRACE_TYPES), _fmt_token, doc="Trace 1 type (MAXH).")
    sweep_points = ScpiSetting(":SENS:SWE:POIN?", ":SENS:SWE:POIN {}", parse_int,
                               strict_int_range(*SWEEP_POINTS_RANGE), doc="Trace points.")
    reference_level_dbm = ScpiSetting(":DISP:WIND:TRAC:Y:RLEV?", ":DISP:WIND:TRAC:Y:RLEV {}", parse_number,
                                      strict_range(*REFERENCE_LEVEL_RANGE_DBM, unit="dBm"),
                                      doc="Reference level (dBm).")
    data_format = ScpiSetting(":FORM:DATA?", ":FORM:DATA {}", parse_data_format,
                              strict_discrete_set(DATA_FORMATS), _fmt_token, doc="Trace transfer format.")
    byte_order = ScpiSetting(":FORM:BORD?", ":FORM:BORD {}", parse_token,
                             strict_discrete_set(BYTE_ORDERS), _fmt_token, doc="REAL,32 byte order.")
    input_port = ScpiSetting(":SENS:FEED?", ":SENS:FEED {}", parse_token,
                             strict_discrete_set(INPUT_PORTS), _fmt_token, doc="RF input or external mixer.")
    mixer_band = ScpiSetting(":SENS:MIX:BAND?", ":SENS:MIX:BAND {}", parse_token,
                             strict_discrete_set(tuple(MIXER_BANDS_HZ)), _fmt_token, doc="External mixer band.")
    hold_count = ScpiSetting(":SENS:AVER:COUN?", ":SENS:AVER:COUN {}", parse_int,
                             strict_int_range(*HOLD_COUNT_RANGE), doc="Average/hold number.")
    continuous_sweep = ScpiSetting(":INIT:CONT?", ":INIT:CONT {}", parse_bool, strict_bool, _fmt_bool,
                                   doc="Continuous (True) or single (False) sweep mode.")
    sweep_time_s = ScpiSetting(":SENS:SWE:TIME?", None, parse_number, doc="Sweep time (s), auto-coupled.")

    def __init__(self, resource: str, timeout_s: float = 10.0, visa_library: str = "@py", *,
                 power_extraction: str = "peak", observer: Observer | None = None) -> None:
        if not timeout_s > 0:
            raise AnalyzerSettingError(f"timeout_s must be > 0, got {timeout_s!r}")
        if power_extraction not in POWER_EXTRACTIONS:
            raise AnalyzerSettingError(f"power_extraction must be one of {', '.join(POWER_EXTRACTIONS)}")
        self.resource = resource
        self.timeout_s = float(timeout_s)
        self.power_extraction = power_extraction
        self.observer = observer
        self._settings: AnalyzerSettings | None = None
        self._sweep_time: float | None = None
        self._hold_count: int | None = None
        self._out_of_step = False
        name, library = resource, visa_library
        if resource.endswith(SIM_SUFFIX):
            name, library = resource[: -len(SIM_SUFFIX)], SIM_SUFFIX
        if library == SIM_SUFFIX:
            library = sim_yaml_path() + SIM_SUFFIX
        self._visa_name = name
        try:
            self._rm = pyvisa.ResourceManager(library)
        except Exception as exc:  # pyvisa raises VisaIOError, OSError or ValueError here
            raise InstrumentError(f"cannot open analyzer {resource!r}: {_one_line(exc)}") from None
        self._res = self._open("open")

    def _open(self, verb: str):
        log.info("%s analyzer %s (timeout %g s)", verb, self.resource, self.timeout_s)
        try:
            return self._rm.open_resource(self._visa_name, read_termination="\n",
                                          write_termination="\n",
                                          timeout=self._timeout_ms(self.timeout_s))
        except Exception as exc:  # pyvisa raises VisaIOError, OSError or ValueError here
            raise InstrumentError(f"cannot {verb} analyzer {self.resource!r}: "
                                  f"{_one_line(exc)}") from None

    # --- low-level link --------------------------------------------------------------------
    @staticmethod
    def _timeout_ms(timeout_s: float) -> int:
        return max(1, int(math.ceil(timeout_s * 1000.0)))

    def _check_link(self) -> None:
        if self._res is None:
            raise InstrumentError(f"analyzer {self.resource!r} is closed")
        if self._out_of_step:
            raise InstrumentError(f"analyzer {self.resource!r} timed out earlier; reopen the connection")

    def _visa_error(self, command: str, exc: Exception, timeout_s: float) -> InstrumentError:
        log.debug("%s << %s: no answer (%s)", self.resource, command, exc)
        if isinstance(exc, VisaIOError) and exc.error_code == constants.StatusCode.error_timeout:
            self._out_of_step = True
            return InstrumentError(f"analyzer {self.resource!r} did not answer {command!r} within {timeout_s:g} s")
        self._out_of_step = True
        return InstrumentError(f"analyzer {self.resource!r}: I/O error on {command!r}: {exc}")

    def _observe(self, command: str, response: str | None) -> None:
        if log.isEnabledFor(logging.DEBUG):  # the SCPI exchange trace of a lab day
            if response is None:
                log.debug("%s << %s", self.resource, command)
            else:
                log.debug("%s << %s >> %s", self.resource, command, _shown(response))
        if self.observer is not None:
            self.observer(command, response)

    def _write(self, command: str) -> None:
        self._check_link()
        try:
            self._res.write(command)
        except (VisaIOError, OSError) as exc:
            raise self._visa_error(command, exc, self.timeout_s) from None
        self._observe(command, None)

    def _query(self, command: str, timeout_s: float | None = None) -> str:
        self._check_link()
        t = self.timeout_s if timeout_s is None else timeout_s
        try:
            if timeout_s is not None:
                self._res.timeout = self._timeout_ms(t)
            try:
                response = self._res.query(command)
            finally:
                if timeout_s is not None:
                    self._res.timeout = self._timeout_ms(self.timeout_s)
        except (VisaIOError, OSError) as exc:
            raise self._visa_error(command, exc, t) from None
        except UnicodeDecodeError:
            raise InstrumentError(f"analyzer {self.resource!r}: non-text answer to {command!r}") from None
        self._observe(command, response)
        return response

    def _query_parsed(self, command: str, parse: Callable[[str], object], what: str):
        response = self._query(command)
        try:
            return parse(response)
        except ValueError as exc:
            raise InstrumentError(f"analyzer {self.resource!r}: bad answer to {command!r} ({what}): {exc}") from None

    def write(self, command: str) -> None:
        """Raw SCPI write (diagnostics escape hatch; errors land in SYST:ERR?)."""
        self._write(command)

    def query(self, command: str) -> str:
        """Raw SCPI query (diagnostics escape hatch)."""
        return self._query(command)

    # --- SpectrumAnalyzer ------------------------------------------------------------------
    def identify(self) -> str:
        idn = self._query("*IDN?").strip()
        parts = [p.strip() for p in idn.split(",")]
        if len(parts) < 4 or not parts[1].upper().startswith("N90"):
            raise InstrumentError(f"{self.resource!r} is not a Keysight X-series analyzer: {idn!r}; "
                                  f"supported: {', '.join(SUPPORTED_MODELS)}")
        return idn

    def pop_errors(self) -> list[str]:
        """Drain SYST:ERR? until '0,...'; return the error entries (empty = none)."""
        errors = []
        for _ in range(MAX_ERROR_QUEUE_READS):
            response = self._query(":SYST:ERR?").strip()
            try:
                code = int(response.split(",", 1)[0])
            except ValueError:
                raise InstrumentError(f"analyzer {self.resource!r}: bad SYST:ERR? answer {response!r}") from None
            if code == 0:
                return errors
            errors.append(response)
        raise InstrumentError(f"analyzer {self.resource!r}: error queue not empty after "
                              f"{MAX_ERROR_QUEUE_READS} reads: {'; '.join(errors[:5])} ...")

    def configure(self, settings: AnalyzerSettings) -> None:
        s = settings
        self._write("*CLS")
        self.continuous_sweep = False  # single-sweep mode: nothing sweeps until acquire triggers
        self.input_port = s.input_port
        if s.input_port == "EMIX":
            self.mixer_band = s.mixer_band  # the band limits the valid center/span: set it first
        self.center_hz = s.center_hz
        self.span_hz = s.span_hz
        self.rbw_hz = s.rbw_hz
        self.vbw_hz = s.vbw_hz
        self.detector = s.detector
        self.trace_type = s.trace_type
        self.sweep_points = s.sweep_points
        self.reference_level_dbm = s.reference_level_dbm
        self.data_format = s.data_format
        self.byte_order = "NORM"
        if s.power_from == "marker":
            self._write(":CALC:MARK1:MODE POS")  # a normal marker ...
            self._write(":CALC:MARK1:TRAC 1")  # ... on the MAX-HOLD trace
        errors = self.pop_errors()
        if errors:
            raise InstrumentError(f"analyzer {self.resource!r} rejected the configuration: {'; '.join(errors)}")
        sweep_time = self.sweep_time_s
        if not sweep_time > 0:
            raise InstrumentError(f"analyzer {self.resource!r}: sweep time {sweep_time!r} s is not positive")
        self._settings, self._sweep_time, self._hold_count = s, float(sweep_time), None

    def read_settings(self) -> AnalyzerSettings:
        port = self.input_port  # on the RF input the mixer band is irrelevant and not queried
        values = dict(
            input_port=port,
            mixer_band=self.mixer_band if port == "EMIX" else AnalyzerSettings().mixer_band,
            center_hz=self.center_hz, span_hz=self.span_hz, rbw_hz=self.rbw_hz, vbw_hz=self.vbw_hz,
            detector=self.detector, trace_type=self.trace_type, sweep_points=self.sweep_points,
            reference_level_dbm=self.reference_level_dbm, data_format=self.data_format,
            # how the driver extracts P_rx, not an instrument state: as configured
            power_from=self._settings.power_from if self._settings else AnalyzerSettings().power_from,
        )
        try:
            return AnalyzerSettings(**values)
        except ValueError as exc:
            raise InstrumentError(f"analyzer {self.resource!r} reports unsupported settings: {exc}") from None

    def hold_count_for(self, dwell_s: float) -> int:
        """Sweeps in one MAX-HOLD sequence that fill ``dwell_s`` (1..10000)."""
        if self._sweep_time is None:
            raise InstrumentError("configure() the analyzer before acquiring")
        low, high = HOLD_COUNT_RANGE
        return int(min(high, max(low, math.floor(dwell_s / self._sweep_time + 1e-9))))

    def acquire(self, dwell_s: float, clock: Clock) -> Acquisition:
        if not (isinstance(dwell_s, (int, float)) and math.isfinite(dwell_s) and dwell_s > 0):
            raise AnalyzerSettingError(f"dwell_s must be a positive number, got {dwell_s!r}")
        s = self._settings
        if s is None or self._sweep_time is None:
            raise InstrumentError("configure() the analyzer before acquiring")
        count = self.hold_count_for(dwell_s)
        if count != self._hold_count:
            self.hold_count = count  # a settings change itself restarts the hold
            self._hold_count = count
        self._write(":TRAC:CLE TRACE1")
        self._write(":INIT:IMM")
        # Writes are not acknowledged: a query makes sure the trigger has been processed before the
        # dwell starts (with a simulated clock the dwell would otherwise pass before the sweep
        # starts) and that the instrument accepted it.
        errors = self.pop_errors()
        if errors:
            raise InstrumentError(f"analyzer {self.resource!r} rejected the trigger: {'; '.join(errors)}")
        started_s = clock.now_s()
        clock.sleep(dwell_s)
        remaining_s = max(0.0, count * self._sweep_time - (clock.now_s() - started_s))
        done = self._query("*OPC?", timeout_s=self.timeout_s + remaining_s).strip()
        if done not in ("1", "+1"):
            raise InstrumentError(f"analyzer {self.resource!r}: *OPC? answered {done!r}, expected 1")
        trace, power_dbm, freq_hz, floor_dbm = self._read_power(s)
        return Acquisition(power_dbm, freq_hz, tuple(np.asarray(trace, dtype=float).tolist()), self._sweep_time, count,
                           s.center_hz, s.span_hz, s.rbw_hz, floor_dbm, started_s, clock.now_s(),
                           dwell_s=float(dwell_s))

    def acquire_converged(self, dwell: ConvergedDwell, clock: Clock) -> Acquisition:
        """Acquire with a convergence-based dwell (:class:`ConvergedDwell`): one MAX-HOLD sequence
        long enough for ``dwell.max_s``, the trace read every ``dwell.poll_s`` until the extracted
        power has stopped growing, then ``:ABOR`` (the held sweeps stay in the trace). Plain
        SCPI: the same commands as :meth:`acquire` plus the abort, so it runs unchanged on the
        real PXA; the last read is the result."""
        s = self._settings
        if s is None or self._sweep_time is None:
            raise InstrumentError("configure() the analyzer before acquiring")
        count = self.hold_count_for(dwell.max_s)
        if count != self._hold_count:
            self.hold_count = count
            self._hold_count = count
        self._write(":TRAC:CLE TRACE1")
        self._write(":INIT:IMM")
        errors = self.pop_errors()  # the sync point of acquire(): the trigger was accepted
        if errors:
            raise InstrumentError(f"analyzer {self.resource!r} rejected the trigger: {'; '.join(errors)}")
        started_s = clock.now_s()
        increments: list[float] = []
        band_increments: list[float] = []  # an FMCW band's mean held power (dwell.band_hz)
        previous_dbm: float | None = None
        previous_band_db: float | None = None
        while True:
            elapsed_s = clock.now_s() - started_s
            # Fixed read times from the trigger, so the stop time does not drift with I/O time.
            next_s = min(dwell.max_s, (math.floor(elapsed_s / dwell.poll_s + 1e-9) + 1) * dwell.poll_s)
            clock.sleep(max(0.0, next_s - elapsed_s))
            trace, power_dbm, freq_hz, floor_dbm = self._read_power(s)
            if previous_dbm is not None:
                increments.append(power_dbm - previous_dbm)
            previous_dbm = power_dbm
            band_db = dwell.band_level_db(trace, s.center_hz, s.span_hz)
            if band_db is not None and previous_band_db is not None:
                band_increments.append(band_db - previous_band_db)
            previous_band_db = band_db
            elapsed_s = clock.now_s() - started_s
            band_done = band_db is None or dwell.converged(band_increments)
            if elapsed_s >= dwell.max_s - 1e-9 or (elapsed_s >= dwell.min_s - 1e-9
                                                   and dwell.converged(increments) and band_done):
                break
        self._write(":ABOR")
        return Acquisition(power_dbm, freq_hz, tuple(np.asarray(trace, dtype=float).tolist()), self._sweep_time, count,
                           s.center_hz, s.span_hz, s.rbw_hz, floor_dbm, started_s, clock.now_s(),
                           dwell_s=round(elapsed_s, 6),  # clock sums leave float dust
                           increments_db=tuple(increments[-dwell.stable_reads:]))

    def _read_power(self, s: AnalyzerSettings) -> tuple[np.ndarray, float, float, float]:
        """(trace, power_dbm, freq_hz, floor_dbm) of the trace as it is now (P_rx as configured)."""
        trace = self.fetch_trace()
        try:
            power_dbm, freq_hz, floor_dbm = analyze_trace(trace, s.center_hz, s.span_hz, s.rbw_hz,
                                                          self.power_extraction)
        except ValueError as exc:
            raise InstrumentError(f"analyzer {self.resource!r}: malformed trace: {exc}") from None
        if s.power_from == "marker":
            power_dbm, freq_hz = self.read_marker(s)
        return trace, power_dbm, freq_hz, floor_dbm

    def read_marker(self, settings: AnalyzerSettings) -> tuple[float, float]:
        """(power_dbm, freq_hz) of marker 1 after a peak search (or placed at fc for the "center"
        extraction); InstrumentError unless both are finite and the level is displayable."""
        if self.power_extraction == "peak":
            self._write(":CALC:MARK1:MAX")
        else:
            self._write(f":CALC:MARK1:X {format_number(settings.center_hz)}")
        freq_hz = self._query_parsed(":CALC:MARK1:X?", parse_number, "marker 1 frequency")
        power_dbm = self._query_parsed(":CALC:MARK1:Y?", parse_number, "marker 1 level")
        low, high = PLAUSIBLE_TRACE_DBM
        if not low <= power_dbm <= high:
            raise InstrumentError(f"analyzer {self.resource!r}: marker 1 level {power_dbm:g} dBm is "
                                  f"outside [{low:g}, {high:g}] dBm")
        return float(power_dbm), float(freq_hz)

    def fetch_trace(self) -> np.ndarray:
        """Trace 1 in dBm; InstrumentError unless it has exactly ``sweep_points`` finite values."""
        s = self._settings
        if s is None:
            raise InstrumentError("configure() the analyzer before fetching traces")
        command = ":TRAC:DATA? TRACE1"
        if s.data_format == "ASC":
            text = self._query(command)
            try:
                values = parse_numbers(text)
            except ValueError as exc:
                raise InstrumentError(f"analyzer {self.resource!r}: malformed trace: {exc}") from None
        else:
            self._check_link()
            try:
                values = self._res.query_binary_values(command, datatype="f", is_big_endian=True,
                                                       container=np.array, expect_termination=True)
            except (VisaIOError, OSError) as exc:
                raise self._visa_error(command, exc, self.timeout_s) from None
            except (ValueError, TypeError, IndexError) as exc:  # pyvisa's block parser
                self._out_of_step = True  # the rest of the block may still be in the buffer
                raise InstrumentError(f"analyzer {self.resource!r}: malformed binary trace: {exc}") from None
            self._observe(command, f"<REAL,32 block: {len(values)} values>")
            values = np.asarray(values, dtype=float)
        if values.size != s.sweep_points:
            raise InstrumentError(f"analyzer {self.resource!r}: malformed trace: {values.size} points, "
                                  f"expected {s.sweep_points}")
        if not np.all(np.isfinite(values)):
            raise InstrumentError(f"analyzer {self.resource!r}: malformed trace: non-finite values")
        return values

    def close(self) -> None:
        res, self._res = getattr(self, "_res", None), None
        if res is not None:
            try:
                res.close()
            except Exception:  # closing a dead socket must not mask the original error
                pass

    def recover(self) -> None:
        """After a timeout or a malformed answer: a new connection (so a late reply cannot be
        read as the answer to the next query), then the campaign settings sent again."""
        self.close()
        self._res = self._open("reopen")
        self._out_of_step = False
        if self._settings is not None:
            self.configure(self._settings)

    def __enter__(self) -> PxaAnalyzer:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    @classmethod
    def settings_descriptors(cls) -> dict[str, ScpiSetting]:
        """Every declarative setting of the driver, by attribute name."""
        return {k: v for k, v in vars(cls).items() if isinstance(v, ScpiSetting)}
