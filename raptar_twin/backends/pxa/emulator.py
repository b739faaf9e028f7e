"""Virtual PXA: a Keysight X-series swept SA served as a raw SCPI socket, fed by the RF model.

The same driver (``backends.pxa.driver``) talks to it over pyvisa-py as to the real instrument. What is
modeled, and how:

* **Command subset**: every header of ``VirtualPXA.commands``, listed in ``docs/scpi.md`` (the
  conformance test parses that table). Headers are in manual notation (``[:SENSe]:BANDwidth|BWIDth
  [:RESolution]``): long or short forms, case-insensitive, optional nodes, aliases, numeric
  suffixes (``MARKer<n>``, 1..12); a compound message's header without a leading colon continues
  the previous header's path (SCPI-1999 Vol. 1, program headers). Unknown headers queue -113
  "Undefined header", a suffix out of range -114; bad values -104/-109/-224; out-of-range numbers
  are clipped and queue -222 (the center frequency is limited to the mixer band with ``:FEED
  EMIX``, to 50 GHz on the RF input). Errors set the IEEE 488.2 event status bits (-1xx command,
  -2xx execution, -3xx and positive device-dependent, -4xx query) that ``*ESR?`` reads and clears.
* **Markers 1..12** on trace 1: peak search (highest point), next peak (the highest peak below the
  marker that falls by the 6 dB peak excursion on both sides, else +202 "No peak found"), X set
  (snapped to the nearest trace point) and query, Y = the trace at the marker, live.
* **Sweeps on the twin clock.** Sweep time is ``K * span / (RBW * min(RBW, VBW))`` (swept-filter
  settling, K = 2) but at least 1 us per trace point. Single mode (``:INIT:CONT 0``): ``:INIT:IMM``
  starts a sequence of ``:AVER:COUN`` sweeps (1 for a WRITE trace); ``*OPC?`` returns when it is
  done, advancing the clock by whatever is still missing (the instrument "takes time"). Sweeps
  are materialized lazily at the next query from the clock's elapsed time.
* **Trace types** (Keysight semantics): MAX HOLD keeps the point-wise maximum; a settings change
  (and ``:INIT``) restarts the hold without clearing the trace (the first sweep after the restart
  overwrites it); ``:TRAC:CLE`` clears to the bottom of the screen (RLEV - 100 dB). Averaging
  and hold share ``:AVER:COUN``. Changing center/span/points re-grids and clears the trace.
* **Trace level.** A CW tone at ``RfConfig.freq_hz`` whose power is ``RfModel`` at the pose
  source's *current true* poses (sampled when sweeps are materialized; the twin holds still during
  a dwell) + DUT drift (OU-covariance process of the lab time, at the sequence start) + analyzer
  jitter (one draw per hold), shaped by a Gaussian RBW filter, on a noise floor DANL + 10 log RBW.
  Noise and the MAX-HOLD statistics come from ``rf.noise``. Random draws use ``self.rng`` (callers
  may replace it per scan point for resume-exact runs); the drift is fixed at construction. The tone is only visible through the external mixer
  (``:FEED EMIX``) in a band that contains it. Detector and VBW only affect the sweep time.
* **Faults** for tests and rehearsals: ``stop_answering()`` (reads, never replies),
  ``inject_trace_fault()`` (malformed traces) and ``silence_dut()`` (the DUT stops transmitting).
"""

from __future__ import annotations

import functools
import math
import re
import struct
import threading
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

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
from raptar_twin.backends.protocols import Clock, ProbePoseSource
from raptar_twin.backends.pxa.scpi import (
    auto_sweep_time_s,
    parse_bool,
    trace_frequencies_hz,
)
from raptar_twin.rf.link_budget import RfModel
from raptar_twin.rf.noise import OuDrift, dbm_to_mw, held_trace_mw, noise_floor_dbm

IDN = "Keysight Technologies,N9030B,VIRTUAL0001,raptar-twin virtual PXA"
ERROR_QUEUE_LENGTH = 100
SCREEN_DEPTH_DB = 100.0  # 10 divisions x 10 dB/div: "bottom of the screen" below the reference level
TRACE_FAULTS = ("garbage", "truncated", "nan", "huge")
#: Largest reply to one message (bytes): a 100001-point ASCII trace is ~1.6 MB.
MAX_REPLY_BYTES = 16 << 20
RF_INPUT_MAX_HZ = 50e9  # N9030B option 550; beyond it only the external mixer input tunes
_LN2 = math.log(2.0)


# --- pose source ---------------------------------------------------------------------------------
class StaticPoseSource:
    """Fixed poses, for standalone use (``serve-analyzer``) and tests."""

    def __init__(self, T_world_probe: np.ndarray, T_world_dut: np.ndarray) -> None:
        self._poses = (np.array(T_world_probe, dtype=float), np.array(T_world_dut, dtype=float))
        self._lock = threading.Lock()

    def set_poses(self, T_world_probe: np.ndarray, T_world_dut: np.ndarray) -> None:
        with self._lock:
            self._poses = (np.array(T_world_probe, dtype=float), np.array(T_world_dut, dtype=float))

    def true_poses(self) -> tuple[np.ndarray, np.ndarray]:
        with self._lock:
            return self._poses[0].copy(), self._poses[1].copy()


# --- SCPI parsing --------------------------------------------------------------------------------
class ScpiError(Exception):
    def __init__(self, code: int, message: str) -> None:
        super().__init__(f'{code},"{message}"')
        self.code, self.message = code, message


SUFFIX = "<n>"  # a node that takes a numeric suffix ('MARKer<n>': MARK, MARK1 .. MARKER12)


def _keyword_forms(keyword: str) -> set[str]:
    """'FREQuency' -> {'FREQUENCY', 'FREQ'}: the long form and the short form (its capitals)."""
    return {keyword.upper(), "".join(ch for ch in keyword if ch.isupper() or ch.isdigit())}


def _node_regex(node: str) -> str:
    """'BANDwidth|BWIDth' -> (?:BANDWIDTH|BWIDTH|BAND|BWID); a trailing '<n>' takes a numeric
    suffix (captured)."""
    suffix = node.endswith(SUFFIX)
    node = node.removesuffix(SUFFIX)
    alts = sorted(set().union(*(_keyword_forms(k) for k in node.split("|"))), key=len, reverse=True)
    rx = "(?:" + "|".join(re.escape(a) for a in alts) + ")"
    return rx + r"(\d*)" if suffix else rx


def compile_header(pattern: str) -> re.Pattern[str]:
    """Compile a manual-style header like '[:SENSe]:DETector:TRACe<n>' to an anchored regex."""
    if pattern.startswith("*"):
        return re.compile("^" + re.escape(pattern.upper()) + "$")
    pieces = []
    for optional, node in re.findall(r"(\[?):([A-Za-z|<>]+)\]?", pattern):
        piece = ":" + _node_regex(node)
        pieces.append(f"(?:{piece})?" if optional else piece)
    return re.compile("^" + "".join(pieces) + "$")


@dataclass(frozen=True)
class ScpiCommand:
    """One supported header in manual notation (as ``docs/scpi.md`` lists it) and its handler:
    ``handler(arg, query)``, or ``handler(suffix, arg, query)`` when ``per_suffix``."""

    header: str
    handler: Callable[..., bytes | str | None]
    suffixes: tuple[int, int] = (1, 1)  # valid numeric suffixes of the '<n>' node (none = 1)
    per_suffix: bool = False


_NUMBER = re.compile(r"^([+-]?(?:\d+\.?\d*|\.\d+)(?:[eE][+-]?\d+)?)\s*([A-Za-z]*)$")
_UNIT_SCALE = {"": 1.0, "HZ": 1.0, "KHZ": 1e3, "MHZ": 1e6, "GHZ": 1e9, "DBM": 1.0, "DB": 1.0,
               "S": 1.0, "MS": 1e-3, "US": 1e-6}


def _parse_number(arg: str) -> float:
    if not arg:
        raise ScpiError(-109, "Missing parameter")
    m = _NUMBER.match(arg.strip())
    if m is None or m.group(2).upper() not in _UNIT_SCALE:
        raise ScpiError(-104, "Data type error")
    return float(m.group(1)) * _UNIT_SCALE[m.group(2).upper()]


def _format_nr3(value: float) -> str:
    """X-series style real: '+6.05000000000000E+010'."""
    mant, exp = f"{value:.14E}".split("E")
    sign = "" if mant.startswith("-") else "+"
    return f"{sign}{mant}E{exp[0]}{int(exp[1:]):03d}"


def _enum(choices: tuple[str, ...]) -> Callable[[str], str]:
    """Accept short or long forms of manual-style tokens ('POSitive'); return the short form."""
    table = {}
    for c in choices:
        short = "".join(ch for ch in c if not ch.islower())
        table[short.upper()] = short
        table[c.upper()] = short

    def parse(arg: str) -> str:
        if not arg:
            raise ScpiError(-109, "Missing parameter")
        key = arg.strip().upper().replace(" ", "")
        if key not in table:
            raise ScpiError(-224, "Illegal parameter value")
        return table[key]

    return parse


def _bool(arg: str) -> bool:
    if not arg.strip():
        raise ScpiError(-109, "Missing parameter")
    try:
        return parse_bool(arg)
    except ValueError:
        raise ScpiError(-224, "Illegal parameter value") from None


def _data_format(arg: str) -> str:
    """ASCii (the ",8" the instrument answers may be sent back) or REAL,32; REAL,64 and INTeger,32
    exist on the X-series but are not modeled."""
    key = arg.strip().upper().replace(" ", "")
    if not key:
        raise ScpiError(-109, "Missing parameter")
    if key in ("ASC", "ASCII", "ASC,8", "ASCII,8"):
        return "ASC"
    if key == "REAL,32":
        return "REAL,32"
    raise ScpiError(-224, "Illegal parameter value")


def _mask(arg: str) -> int:
    """An IEEE 488.2 register mask: a number rounded to an integer, 0..255 (else -222)."""
    v = round(_parse_number(arg))
    if not 0 <= v <= 255:
        raise ScpiError(-222, "Data out of range")
    return int(v)


# IEEE 488.2 (11.5.1) standard event status register bits.
ESR_OPC, ESR_QUERY_ERROR, ESR_DEVICE_ERROR = 1, 4, 8
ESR_EXECUTION_ERROR, ESR_COMMAND_ERROR, ESR_PON = 16, 32, 128
# Status byte (IEEE 488.2 11.2; Keysight X-series: bit 2 = error/event queue not empty).
STB_ERROR_QUEUE, STB_MAV, STB_ESB, STB_MSS = 4, 16, 32, 64
MARKERS = 12
PEAK_EXCURSION_DB = 6.0  # X-series preset peak excursion, the criterion of next-peak searches
SCPI_NAN_REPLY = "+9.91000000000000E+037"  # what an off marker's X/Y answers


def esr_bit(code: int) -> int:
    """The event status bit an error code sets: -1xx command, -2xx execution, -4xx query,
    -3xx and positive (device-specific) device-dependent."""
    if -199 <= code <= -100:
        return ESR_COMMAND_ERROR
    if -299 <= code <= -200:
        return ESR_EXECUTION_ERROR
    if -499 <= code <= -400:
        return ESR_QUERY_ERROR
    return ESR_DEVICE_ERROR if code != 0 else 0


def find_peaks(trace_db: np.ndarray, excursion_db: float = PEAK_EXCURSION_DB) -> np.ndarray:
    """Indices of the peaks of a trace: local maxima that fall by at least ``excursion_db`` on
    both sides before the trace rises above them again (a trace edge is no fall)."""
    t = np.asarray(trace_db, dtype=float)
    if t.size < 3:
        return np.zeros(0, dtype=int)
    candidates = np.flatnonzero((t[1:-1] > t[:-2]) & (t[1:-1] >= t[2:])) + 1

    def falls(i: int, step: int) -> bool:
        j = i + step
        while 0 <= j < t.size:
            if t[j] > t[i]:
                return False
            if t[i] - t[j] >= excursion_db:
                return True
            j += step
        return False

    return np.array([i for i in candidates if falls(i, -1) and falls(i, 1)], dtype=int)


@dataclass
class _Marker:
    mode: str = "OFF"  # "POS" (normal) or "OFF"
    x_hz: float = 0.0
    trace: int = 1


@dataclass
class _State:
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


@dataclass(frozen=True)
class _Param:
    attr: str
    parse: Callable[[str], object]
    fmt: Callable[[object], str]
    low: float | None = None
    high: float | None = None
    regrid: bool = False  # changing it re-grids the trace (clears it)


_PARAMS: dict[str, _Param] = {
    "[:SENSe]:FREQuency:CENTer": _Param("center_hz", _parse_number, _format_nr3, *CENTER_RANGE_HZ, True),
    "[:SENSe]:FREQuency:SPAN": _Param("span_hz", _parse_number, _format_nr3, *SPAN_RANGE_HZ, True),
    "[:SENSe]:BANDwidth|BWIDth[:RESolution]": _Param("rbw_hz", _parse_number, _format_nr3, *RBW_RANGE_HZ),
    "[:SENSe]:BANDwidth|BWIDth:VIDeo": _Param("vbw_hz", _parse_number, _format_nr3, *VBW_RANGE_HZ),
    "[:SENSe]:DETector:TRACe<n>": _Param("detector", _enum(("AVERage", "NEGative", "NORMal", "POSitive",
                                                            "SAMPle", "QPEak", "EAVerage", "RAVerage")), str),
    ":TRACe<n>:TYPE": _Param("trace_type", _enum(("WRITe", "AVERage", "MAXHold", "MINHold")), str),
    "[:SENSe]:SWEep:POINts": _Param("sweep_points", _parse_number, lambda v: str(int(v)), *SWEEP_POINTS_RANGE, True),
    "[:SENSe]:AVERage:COUNt": _Param("hold_count", _parse_number, lambda v: str(int(v)), *HOLD_COUNT_RANGE),
    ":DISPlay:WINDow<n>:TRACe:Y[:SCALe]:RLEVel": _Param("reference_level_dbm", _parse_number, _format_nr3,
                                                         *REFERENCE_LEVEL_RANGE_DBM),
    ":FORMat[:TRACe][:DATA]": _Param("data_format", _data_format,
                                     lambda v: "ASC,8" if v == "ASC" else str(v)),
    ":FORMat:BORDer": _Param("byte_order", _enum(("NORMal", "SWAPped")), str),
    "[:SENSe]:FEED": _Param("input_port", _enum(("RF", "EMIXer")), str),
    "[:SENSe]:MIXer:BAND": _Param("mixer_band", _enum(tuple(MIXER_BANDS_HZ)), str),
    ":INITiate:CONTinuous": _Param("continuous", _bool, lambda v: "1" if v else "0"),
}
_INT_ATTRS = {"sweep_points", "hold_count"}
_TRANSFER_ATTRS = {"data_format", "byte_order"}


class VirtualPXA:
    """Instrument state machine; ``handle(message)`` answers one SCPI message (thread-safe)."""

    def __init__(self, model: RfModel, pose_source: ProbePoseSource, clock: Clock,
                 rng: np.random.Generator, noise: bool = True) -> None:
        self.model, self.pose_source, self.clock, self.rng = model, pose_source, clock, rng
        self.noise = bool(noise) and model.config.noise_enabled
        self._lock = threading.RLock()
        self._drift = OuDrift(model.config.dut_drift_sigma_db, model.config.dut_drift_tau_s, rng)
        self._answering = True
        self._trace_fault: str | None = None
        self._trace_faults_left: int | None = None  # None: until switched off
        self._dut_off_pending_s: float | None = None
        self._dut_off_until_s = -math.inf  # lab time the DUT transmits again
        markers = (1, MARKERS)
        commands = [
            ScpiCommand("*IDN", self._idn),
            ScpiCommand("*RST", self._rst),
            ScpiCommand("*CLS", self._cls),
            ScpiCommand("*OPC", self._opc),
            ScpiCommand("*WAI", self._wai),
            ScpiCommand("*ESR", self._esr_query),
            ScpiCommand("*ESE", self._ese_cmd),
            ScpiCommand("*SRE", self._sre_cmd),
            ScpiCommand("*STB", self._stb_query),
            ScpiCommand(":ABORt", self._abort),
            ScpiCommand(":SYSTem:ERRor[:NEXT]", self._syst_err),
            ScpiCommand(":SYSTem:ERRor:ALL", self._syst_err_all),
            ScpiCommand(":INITiate[:IMMediate]", self._init_imm),
            ScpiCommand(":INITiate:RESTart", self._init_imm),
            ScpiCommand("[:SENSe]:SWEep:TIME", self._sweep_time),
            ScpiCommand(":TRACe:CLEar", self._trace_clear),
            ScpiCommand(":TRACe[:DATA]", self._trace_data),
            ScpiCommand(":CALCulate:MARKer<n>:MAXimum", self._marker_max, markers, True),
            ScpiCommand(":CALCulate:MARKer<n>:MAXimum:NEXT", self._marker_next, markers, True),
            ScpiCommand(":CALCulate:MARKer<n>:X", self._marker_x, markers, True),
            ScpiCommand(":CALCulate:MARKer<n>:Y", self._marker_y, markers, True),
            ScpiCommand(":CALCulate:MARKer<n>:STATe", self._marker_state, markers, True),
            ScpiCommand(":CALCulate:MARKer<n>:MODE", self._marker_mode, markers, True),
            ScpiCommand(":CALCulate:MARKer<n>:TRACe", self._marker_trace, markers, True),
            ScpiCommand(":CALCulate:MARKer:AOFF", self._marker_aoff),
        ]
        commands += [ScpiCommand(header, functools.partial(self._set_or_query, spec))
                     for header, spec in _PARAMS.items()]
        self._table = [(compile_header(c.header), c) for c in commands]
        self.errors: deque[str] = deque()
        self._esr = ESR_PON  # power on; *ESE/*SRE survive *RST (IEEE 488.2 10.32)
        self._ese = 0
        self._sre = 0
        self._opc_armed = False
        self._mav = False
        self._reset()

    @property
    def commands(self) -> tuple[ScpiCommand, ...]:
        """Every supported header (the rows of docs/scpi.md)."""
        return tuple(c for _, c in self._table)

    def commands_for(self, header: str) -> list[ScpiCommand]:
        """The commands an absolute header (no '?', no argument) resolves to (one, or none)."""
        return [c for rx, c in self._table if rx.match(header.strip().upper())]

    # --- fault injection (test API of the emulator itself) -----------------------------------
    @property
    def answering(self) -> bool:
        return self._answering

    def stop_answering(self) -> None:
        """From now on the instrument reads every message and never replies (a hung PXA)."""
        self._answering = False

    def resume_answering(self) -> None:
        self._answering = True

    def inject_trace_fault(self, kind: str | None, count: int | None = None) -> None:
        """Corrupt trace answers: garbage token, truncated, NaN or absurd value; None = off.
        ``count``: only that many answers, then clean again (None: every answer)."""
        if kind is not None and kind not in TRACE_FAULTS:
            raise ValueError(f"unknown trace fault {kind!r}; valid: {', '.join(TRACE_FAULTS)}")
        self._trace_fault, self._trace_faults_left = kind, count

    def silence_dut(self, duration_s: float) -> None:
        """The DUT stops transmitting for ``duration_s`` of lab time from the next sweep
        sequence on (a radar module that dropped out and came back)."""
        self._dut_off_pending_s = float(duration_s)

    def _count_trace_fault(self) -> None:
        if self._trace_faults_left is not None:
            self._trace_faults_left -= 1
            if self._trace_faults_left <= 0:
                self._trace_fault, self._trace_faults_left = None, None

    # --- state -----------------------------------------------------------------------------
    def _reset(self) -> None:
        self.state = _State()
        self._seq_active = False
        self._seq_start_s = 0.0
        self._seq_total: float = 0
        self._seq_done = 0
        self._hold_done = 0
        self._jitter_db: float | None = None
        self._trace_mw = self._bottom_trace()
        self._markers = [_Marker() for _ in range(MARKERS)]
        self._opc_armed = False  # *RST idles the operation-complete detection (IEEE 488.2 10.32)
        if self.state.continuous:
            self._start_sequence()

    def _bottom_trace(self) -> np.ndarray:
        return np.full(self.state.sweep_points, dbm_to_mw(self.state.reference_level_dbm - SCREEN_DEPTH_DB))

    @property
    def sweep_time_s(self) -> float:
        s = self.state
        return auto_sweep_time_s(s.span_hz, s.rbw_hz, s.vbw_hz, s.sweep_points)

    def queue_error(self, code: int, message: str) -> None:
        """Queue an SCPI error from outside a command (the transport: a line too long)."""
        with self._lock:
            self._push_error(code, message)

    def _push_error(self, code: int, message: str) -> None:
        self._esr |= esr_bit(code)
        if len(self.errors) >= ERROR_QUEUE_LENGTH - 1:
            if len(self.errors) == ERROR_QUEUE_LENGTH - 1:
                self.errors.append('-350,"Queue overflow"')
                self._esr |= esr_bit(-350)
            return
        self.errors.append(f'{code:+d},"{message}"' if code > 0 else f'{code},"{message}"')

    def _restart_hold(self) -> None:
        # The jitter of the new hold is drawn when its first sweep materializes, so only sweeps
        # consume random draws (a resumed run re-sending a setting draws the same numbers).
        self._hold_done = 0
        self._jitter_db = None

    def _start_sequence(self) -> None:
        s = self.state
        self._seq_active = True
        self._seq_start_s = self.clock.now_s()
        if self._dut_off_pending_s is not None:
            self._dut_off_until_s = self._seq_start_s + self._dut_off_pending_s
            self._dut_off_pending_s = None
        self._seq_done = 0
        self._seq_total = math.inf if s.continuous else (1 if s.trace_type == "WRIT" else s.hold_count)
        self._restart_hold()

    def _sequence_end_s(self) -> float:
        return self._seq_start_s + self._seq_total * self.sweep_time_s

    def _signal_trace_mw(self, freqs_hz: np.ndarray) -> np.ndarray:
        s, cfg = self.state, self.model.config
        if s.input_port != "EMIX":
            return np.zeros_like(freqs_hz)  # the RF input does not reach 60 GHz
        low, high = MIXER_BANDS_HZ[s.mixer_band]
        if not low <= cfg.freq_hz <= high or self._seq_start_s < self._dut_off_until_s:
            return np.zeros_like(freqs_hz)
        if self._jitter_db is None:
            sigma = self.model.config.analyzer_jitter_sigma_db
            self._jitter_db = float(self.rng.normal(0.0, sigma)) if self.noise and sigma > 0 else 0.0
        T_probe, T_dut = self.pose_source.true_poses()
        p_dbm = self.model.received_power_dbm(T_probe, T_dut, None) + self._jitter_db
        if self.noise:
            p_dbm += self._drift.offset_db(self._seq_start_s)
        shape = np.exp(-4.0 * _LN2 * ((freqs_hz - cfg.freq_hz) / s.rbw_hz) ** 2)  # -3 dB at +-RBW/2
        return float(dbm_to_mw(p_dbm)) * shape

    def _materialize(self) -> None:
        """Fold the sweeps completed since the last call into the trace."""
        if not self._seq_active:
            return
        st = self.sweep_time_s
        completed = min(self._seq_total, math.floor((self.clock.now_s() - self._seq_start_s) / st + 1e-9))
        new = int(completed - self._seq_done)
        if new <= 0:
            return
        s = self.state
        freqs = trace_frequencies_hz(s.center_hz, s.span_hz, s.sweep_points)
        signal = self._signal_trace_mw(freqs)
        noise_mw = float(dbm_to_mw(noise_floor_dbm(self.model.config.danl_dbm_per_hz, s.rbw_hz)))
        rng = self.rng if self.noise else None
        fresh = held_trace_mw(signal, noise_mw, new, s.trace_type, rng)
        if self._hold_done == 0 or s.trace_type == "WRIT":
            self._trace_mw = fresh
        elif s.trace_type == "MAXH":
            self._trace_mw = np.maximum(self._trace_mw, fresh)
        elif s.trace_type == "MINH":
            self._trace_mw = np.minimum(self._trace_mw, fresh)
        else:  # AVER: weight old and new log-power averages by their sweep counts (capped at the count)
            w_old = min(self._hold_done, s.hold_count)
            w_new = min(new, s.hold_count)
            avg_db = (w_old * np.log10(self._trace_mw) + w_new * np.log10(fresh)) / (w_old + w_new)
            self._trace_mw = 10.0**avg_db
        self._hold_done += new
        self._seq_done = int(completed)
        if self._seq_done >= self._seq_total:
            self._seq_active = False

    # --- command handlers (arg, is_query) -> response -------------------------------------
    def _idn(self, arg: str, query: bool):
        return IDN if query else self._undefined()

    def _rst(self, arg: str, query: bool):
        if query:
            return self._undefined()
        self._reset()
        return None

    def _cls(self, arg: str, query: bool):
        if query:
            return self._undefined()
        self.errors.clear()
        self._esr = 0
        self._opc_armed = False
        return None

    def _wait_sequence(self) -> None:
        self._materialize()
        if self._seq_active and math.isfinite(self._seq_total):
            remaining = self._sequence_end_s() - self.clock.now_s()
            if remaining > 0:
                self.clock.sleep(remaining)
            self._materialize()

    def _sequence_pending(self) -> bool:
        """A single-sweep sequence still running (continuous sweeping is never 'pending')."""
        self._materialize()
        return self._seq_active and math.isfinite(self._seq_total)

    def _opc(self, arg: str, query: bool):
        if not query:  # set ESR bit 0 once the pending sweeps are done (checked when status is read)
            self._opc_armed = True
            self._update_opc()
            return None
        self._wait_sequence()
        return "1"

    def _update_opc(self) -> None:
        if self._opc_armed and not self._sequence_pending():
            self._esr |= ESR_OPC
            self._opc_armed = False

    def _esr_query(self, arg: str, query: bool):
        if not query:
            return self._undefined()
        self._update_opc()
        value, self._esr = self._esr, 0  # reading clears the register
        return str(value)

    def _ese_cmd(self, arg: str, query: bool):
        if query:
            return str(self._ese)
        self._ese = _mask(arg)
        return None

    def _sre_cmd(self, arg: str, query: bool):
        if query:
            return str(self._sre)
        self._sre = _mask(arg) & ~STB_MSS  # bit 6 of the enable register is ignored
        return None

    def _stb_query(self, arg: str, query: bool):
        if not query:
            return self._undefined()
        self._update_opc()
        stb = (STB_ERROR_QUEUE if self.errors else 0) | (STB_MAV if self._mav else 0)
        stb |= STB_ESB if self._esr & self._ese else 0
        stb |= STB_MSS if stb & self._sre else 0
        return str(stb)

    def _abort(self, arg: str, query: bool):
        if query:
            return self._undefined()
        self._materialize()  # sweeps already done stay in the trace
        if self.state.continuous:
            self._start_sequence()  # a continuous sweep restarts at once
        else:
            self._seq_active = False
        return None

    def _wai(self, arg: str, query: bool):
        if query:
            return self._undefined()
        self._wait_sequence()
        return None

    def _syst_err(self, arg: str, query: bool):
        if not query:
            return self._undefined()
        return self.errors.popleft() if self.errors else '+0,"No error"'

    def _syst_err_all(self, arg: str, query: bool):
        if not query:
            return self._undefined()
        entries = list(self.errors) or ['+0,"No error"']
        self.errors.clear()
        return ",".join(entries)

    def _init_imm(self, arg: str, query: bool):
        if query:
            return self._undefined()
        self._materialize()
        self._start_sequence()
        return None

    def _sweep_time(self, arg: str, query: bool):
        if not query:
            raise ScpiError(-221, "Settings conflict;sweep time is auto-coupled in the virtual PXA")
        return _format_nr3(self.sweep_time_s)

    def _trace_name(self, arg: str) -> None:
        if not re.fullmatch(r"TRACE[1-6]", arg.strip().upper()):
            raise ScpiError(-224 if arg.strip() else -109, "Illegal parameter value" if arg.strip() else "Missing parameter")

    def _trace_clear(self, arg: str, query: bool):
        if query:
            return self._undefined()
        self._trace_name(arg)
        self._materialize()
        self._trace_mw = self._bottom_trace()
        self._hold_done = 0
        return None

    def _trace_data(self, arg: str, query: bool):
        if not query:
            return self._undefined()
        self._trace_name(arg)
        self._materialize()
        values = 10.0 * np.log10(self._trace_mw)
        reply = self._encode_trace(values)
        self._count_trace_fault()
        return reply

    def _encode_trace(self, values: np.ndarray) -> bytes | str:
        fault = self._trace_fault
        v = values.tolist()
        if fault == "truncated":
            v = v[: max(1, len(v) // 2)]
        elif fault in ("nan", "huge") and v:
            v[len(v) // 2] = math.nan if fault == "nan" else 1e30
        if self.state.data_format == "ASC":
            if fault == "garbage" and v:
                text = [f"{x:.9E}" for x in v]
                text[len(text) // 2] = "-3.1E+01#!"
                return ",".join(text)
            # One %-format of the whole trace: several times faster than a join of f-strings.
            return ",".join(["%.9E"] * len(v)) % tuple(v)
        order = ">" if self.state.byte_order == "NORM" else "<"
        data = struct.pack(f"{order}{len(v)}f", *v)
        if fault == "garbage":
            return b"#9garbage" + data
        n = str(len(data))
        return b"#" + str(len(n)).encode() + n.encode() + data

    # --- markers (on trace 1; Y reads the live trace at the marker's trace point) -------------
    def _freqs_hz(self) -> np.ndarray:
        s = self.state
        return trace_frequencies_hz(s.center_hz, s.span_hz, s.sweep_points)

    def _point_of(self, marker: _Marker) -> int:
        return int(np.argmin(np.abs(self._freqs_hz() - marker.x_hz)))

    def _place(self, marker: _Marker, index: int) -> None:
        marker.mode = "POS"
        marker.x_hz = float(self._freqs_hz()[index])

    def _turn_on(self, marker: _Marker) -> None:
        """An off marker turned on appears at the center of the screen."""
        if marker.mode == "OFF":
            self._place(marker, self.state.sweep_points // 2)

    def _marker_max(self, n: int, arg: str, query: bool):
        if query:
            return self._undefined()
        self._materialize()
        self._place(self._markers[n - 1], int(np.argmax(self._trace_mw)))
        return None

    def _marker_next(self, n: int, arg: str, query: bool):
        if query:
            return self._undefined()
        marker = self._markers[n - 1]
        if marker.mode == "OFF":  # X-series: an off marker is turned on by a peak search
            return self._marker_max(n, arg, query)
        self._materialize()
        trace_db = 10.0 * np.log10(self._trace_mw)
        here_db = trace_db[self._point_of(marker)]
        lower = [i for i in find_peaks(trace_db) if trace_db[i] < here_db]
        if not lower:
            raise ScpiError(202, "No peak found")  # the marker stays where it is
        self._place(marker, max(lower, key=lambda i: trace_db[i]))
        return None

    def _marker_x(self, n: int, arg: str, query: bool):
        marker = self._markers[n - 1]
        if query:
            return _format_nr3(marker.x_hz) if marker.mode != "OFF" else SCPI_NAN_REPLY
        x_hz = _parse_number(arg)
        freqs = self._freqs_hz()
        if not freqs[0] <= x_hz <= freqs[-1]:
            self._push_error(-222, "Data out of range")
        self._place(marker, int(np.argmin(np.abs(freqs - x_hz))))
        return None

    def _marker_y(self, n: int, arg: str, query: bool):
        if not query:
            return self._undefined()
        marker = self._markers[n - 1]
        if marker.mode == "OFF":
            return SCPI_NAN_REPLY
        self._materialize()
        return _format_nr3(float(10.0 * np.log10(self._trace_mw[self._point_of(marker)])))

    def _marker_state(self, n: int, arg: str, query: bool):
        marker = self._markers[n - 1]
        if query:
            return "0" if marker.mode == "OFF" else "1"
        if _bool(arg):
            self._turn_on(marker)
        else:
            marker.mode = "OFF"
        return None

    def _marker_mode(self, n: int, arg: str, query: bool):
        marker = self._markers[n - 1]
        if query:
            return marker.mode
        if _enum(("POSition", "OFF"))(arg) == "POS":  # DELTa and FIXed are not modeled
            self._turn_on(marker)
        else:
            marker.mode = "OFF"
        return None

    def _marker_trace(self, n: int, arg: str, query: bool):
        marker = self._markers[n - 1]
        if query:
            return str(marker.trace)
        if _parse_number(arg) != 1:
            raise ScpiError(-224, "Illegal parameter value;only TRACE1 is modeled")
        return None

    def _marker_aoff(self, arg: str, query: bool):
        if query:
            return self._undefined()
        for marker in self._markers:
            marker.mode = "OFF"
        return None

    def _undefined(self):
        raise ScpiError(-113, "Undefined header")

    def _set_or_query(self, spec: _Param, arg: str, query: bool):
        s = self.state
        if query:
            self._materialize()
            return spec.fmt(getattr(s, spec.attr))
        value = spec.parse(arg)
        if spec.low is not None:
            v = float(value)
            low, high = spec.low, spec.high
            if spec.attr == "center_hz":  # the selected input limits the tunable range
                low, high = MIXER_BANDS_HZ[s.mixer_band] if s.input_port == "EMIX" else (low, RF_INPUT_MAX_HZ)
            if not low <= v <= high:
                self._push_error(-222, "Data out of range")
                v = min(max(v, low), high)
            value = int(round(v)) if spec.attr in _INT_ATTRS else v
        if value == getattr(s, spec.attr):
            return None
        self._materialize()
        setattr(s, spec.attr, value)
        if spec.attr in _TRANSFER_ATTRS:
            return None  # how traces are sent, not how they are measured
        if spec.attr == "continuous":
            if value:
                self._start_sequence()
            else:
                self._seq_active = False
            return None
        if spec.regrid:
            self._trace_mw = self._bottom_trace()
        # A settings change restarts the hold (and a running sequence) without clearing the trace.
        if self._seq_active:
            self._start_sequence()
        else:
            self._restart_hold()
        return None

    # --- dispatch -------------------------------------------------------------------------
    def _dispatch(self, head: str, arg: str) -> bytes | str | None:
        """Run one absolute header (upper case, '?' for a query) with its argument."""
        query = head.endswith("?")
        if query:
            head = head[:-1]
        for rx, command in self._table:
            m = rx.match(head)
            if m:
                break
        else:
            return self._undefined()
        n = next((int(g) for g in m.groups() if g), 1)
        if not command.suffixes[0] <= n <= command.suffixes[1]:
            raise ScpiError(-114, "Header suffix out of range")
        return command.handler(n, arg, query) if command.per_suffix else command.handler(arg, query)

    def handle(self, message: str) -> bytes | None:
        """Process one message (';'-separated units); return the reply (no terminator) or None."""
        replies: list[bytes] = []
        size = 0
        path = ""  # a header without a leading ':' continues the previous header's path
        with self._lock:
            for unit in message.split(";"):
                unit = unit.strip()
                if not unit:
                    continue
                head, _, arg = unit.replace("\t", " ").partition(" ")
                head = head.upper()
                if not head.startswith("*"):  # common commands do not change the path
                    head = head if head.startswith(":") else f"{path}:{head}"
                    path = head.rstrip("?").rsplit(":", 1)[0]
                self._mav = bool(replies)
                try:
                    r = self._dispatch(head, arg.strip())
                except ScpiError as exc:
                    self._push_error(exc.code, exc.message)
                    continue
                if r is None:
                    continue
                r = r if isinstance(r, bytes) else r.encode()
                size += len(r) + 1
                if size > MAX_REPLY_BYTES:  # the rest of the message is not executed
                    self._push_error(-223, "Too much data;reply too long, message aborted")
                    break
                replies.append(r)
        return b";".join(replies) if replies else None


def standalone_emulator(seed: int = 0) -> VirtualPXA:
    """Virtual PXA on the nominal rig: probe 5 cm above the DUT on boresight, sim clock."""
    from raptar_twin.backends.clock import SimClock
    from raptar_twin.geometry import make_transform, probe_pose
    from raptar_twin.rf import build_rf_model

    T_dut = make_transform(None, [0.44, 0.17, 0.1225])  # DUT fixture top (released lab scripts)
    T_probe = probe_pose(T_dut, 0.0, 0.0, 0.05)
    return VirtualPXA(build_rf_model(), StaticPoseSource(T_probe, T_dut), SimClock(),
                      np.random.default_rng(seed))
