"""Virtual PXA: a Keysight X-series swept SA served as a raw SCPI socket, fed by the RF model.

The same driver (``backends.pxa.driver``) talks to it over pyvisa-py as to the real instrument.
This module is the instrument's front: it parses messages and dispatches each unit through the
command table, under one lock. The parts it is made of, each in its own module:

* ``command_table``: every header of ``VirtualPXA.commands`` (listed in ``docs/scpi.md``, which
  the conformance test parses), its form and handler, and the settings with their validators;
  ``scpi_syntax``: the header notation and the argument parsers. A compound message's header
  without a leading colon continues the previous header's path (SCPI-1999 Vol. 1, program
  headers). Unknown headers queue -113 "Undefined header", a suffix out of range -114; bad
  values -104/-109/-224; out-of-range numbers are clipped and queue -222 (the center frequency
  is limited to the mixer band with ``:FEED EMIX``, to 44 GHz on the RF input, option 544).
* ``status_model``: the error queue and the IEEE 488.2 status registers (``*ESR?``, ``*STB?``,
  ``*OPC``).
* ``sweep``: sweeps on the twin clock, the trace types, and the trace level from the RF model
  with its noise (the measurement physics); an FMCW DUT (``emission``) through
  ``swept_response`` (chirps meeting the swept LO) and ``fmcw_hold`` (its held trace).
* ``markers``: markers 1..12 on trace 1; ``trace_encoding``: ASCii, REAL,32 and REAL,64 transfer.
* ``measurement_app``: the Spectrum Analyzer mode's catalogs, the Swept SA results
  (``:READ``/``:FETCh:SAN1?``), start/stop, Auto Tune; ``instrument_state``: settings, options.
* ``injected_faults``: ``stop_answering()`` (reads, never replies), ``inject_trace_fault()``
  (malformed traces) and ``silence_dut()`` (the DUT stops transmitting).
"""

from __future__ import annotations

import threading

import numpy as np

from raptar_twin.backends.protocols import Clock, ProbePoseSource
from raptar_twin.backends.pxa.command_table import (
    INT_ATTRS,
    TRANSFER_ATTRS,
    CommandTable,
    ScpiCommand,
    SettingParam,
    build_commands,
)
from raptar_twin.backends.pxa.injected_faults import InjectedFaults
from raptar_twin.backends.pxa.instrument_state import InstrumentState, tunable_range_hz
from raptar_twin.backends.pxa.markers import Markers
from raptar_twin.backends.pxa.measurement_app import SpectrumAnalyzerApp
from raptar_twin.backends.pxa.scpi_syntax import ScpiError, format_nr3, trace_name_arg
from raptar_twin.backends.pxa.status_model import StatusModel
from raptar_twin.backends.pxa.sweep import Sweeper
from raptar_twin.rf.emission import Emission
from raptar_twin.rf.link_budget import RfModel

IDN = "Keysight Technologies,N9030B,VIRTUAL0001,raptar-twin virtual PXA"
#: Largest reply to one message (bytes): a 100001-point ASCII trace is ~1.6 MB.
MAX_REPLY_BYTES = 16 << 20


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


class VirtualPXA:
    """Instrument state machine; ``handle(message)`` answers one SCPI message (thread-safe)."""

    def __init__(self, model: RfModel, pose_source: ProbePoseSource, clock: Clock,
                 rng: np.random.Generator, noise: bool = True,
                 emission: Emission | None = None) -> None:
        self._lock = threading.RLock()
        self.faults = InjectedFaults()
        self.sweeper = Sweeper(model, pose_source, clock, rng, noise, self.faults, emission)
        self.status = StatusModel(self.sweeper)
        self.markers = Markers(self.sweeper, self.status)
        self.app = SpectrumAnalyzerApp(self.sweeper, self.status)
        self._table = CommandTable(build_commands(self), self.app.unmatched_header)
        self.preset()

    # --- what the rest of the twin reads and sets -----------------------------------------------
    @property
    def model(self) -> RfModel:
        return self.sweeper.model

    @property
    def clock(self) -> Clock:
        return self.sweeper.clock

    @property
    def noise(self) -> bool:
        return self.sweeper.noise

    @property
    def rng(self) -> np.random.Generator:
        """The generator of the sweeps' random draws (replaceable per scan point)."""
        return self.sweeper.rng

    @rng.setter
    def rng(self, rng: np.random.Generator) -> None:
        self.sweeper.rng = rng

    @property
    def pose_source(self) -> ProbePoseSource:
        return self.sweeper.pose_source

    @pose_source.setter
    def pose_source(self, source: ProbePoseSource) -> None:
        self.sweeper.pose_source = source

    @property
    def state(self) -> InstrumentState:
        return self.sweeper.state

    @property
    def errors(self):
        return self.status.errors

    @property
    def sweep_time_s(self) -> float:
        return self.sweeper.sweep_time_s

    @property
    def commands(self) -> tuple[ScpiCommand, ...]:
        """Every supported header (the rows of docs/scpi.md)."""
        return self._table.commands

    def commands_for(self, header: str) -> list[ScpiCommand]:
        """The commands an absolute header (no '?', no argument) resolves to (one, or none)."""
        return self._table.commands_for(header)

    def queue_error(self, code: int, message: str) -> None:
        """Queue an SCPI error from outside a command (the transport: a line too long)."""
        with self._lock:
            self.status.push_error(code, message)

    # --- fault injection (test API of the emulator itself) -------------------------------------
    @property
    def answering(self) -> bool:
        return self.faults.answering

    def stop_answering(self) -> None:
        """From now on the instrument reads every message and never replies (a hung PXA)."""
        self.faults.answering = False

    def resume_answering(self) -> None:
        self.faults.answering = True

    def inject_trace_fault(self, kind: str | None, count: int | None = None) -> None:
        """Corrupt trace answers (see ``InjectedFaults.inject_trace_fault``)."""
        self.faults.inject_trace_fault(kind, count)

    def silence_dut(self, duration_s: float) -> None:
        """The DUT stops transmitting for ``duration_s`` of lab time from the next sweep sequence on."""
        self.faults.silence_dut(duration_s)

    # --- command handlers (arg, is_query) -> reply; the table checked the form -----------------
    def identify(self, arg: str, query: bool) -> str:
        return IDN

    def preset(self, arg: str = "", query: bool = False) -> None:
        """``*RST``: the X-series preset; ``*ESE``/``*SRE`` survive it (IEEE 488.2 10.32)."""
        self.sweeper.preset()
        self.markers.preset()
        self.status.preset()
        if self.sweeper.state.continuous:
            self.sweeper.start_sequence()

    def abort(self, arg: str, query: bool) -> None:
        self.sweeper.abort()

    def initiate(self, arg: str, query: bool) -> None:
        self.sweeper.materialize()
        self.sweeper.start_sequence()

    def sweep_time(self, arg: str, query: bool) -> str:
        return format_nr3(self.sweeper.sweep_time_s)

    def clear_trace(self, arg: str, query: bool) -> None:
        trace_name_arg(arg)
        self.sweeper.clear_trace()

    def trace_data(self, arg: str, query: bool) -> bytes | str:
        trace_name_arg(arg)
        self.sweeper.materialize()
        values = 10.0 * np.log10(self.sweeper.trace_mw)
        s = self.sweeper.state
        return self.faults.trace_reply(values.tolist(), s.data_format, s.byte_order)

    def set_or_query(self, spec: SettingParam, arg: str, query: bool) -> str | None:
        s = self.sweeper.state
        if query:
            self.sweeper.materialize()
            return spec.fmt(getattr(s, spec.attr))
        value = spec.parse(arg)
        if spec.low is not None:
            value = self._clipped(spec, float(value))  # type: ignore[arg-type]
        if value == getattr(s, spec.attr):
            return None
        self.sweeper.materialize()
        setattr(s, spec.attr, value)
        if spec.attr in TRANSFER_ATTRS:
            return None
        if spec.attr == "continuous":
            if value:
                self.sweeper.start_sequence()
            else:
                self.sweeper.stop_sequence()
            return None
        self.sweeper.settings_changed(spec.regrid)
        return None

    def _clipped(self, spec: SettingParam, v: float) -> float | int:
        """The value within the setting's range (else clipped, with -222 queued)."""
        low, high = spec.low, spec.high
        if spec.attr == "center_hz":  # the selected input limits the tunable range
            low, high = tunable_range_hz(self.sweeper.state)
        if not low <= v <= high:
            self.status.push_error(-222, "Data out of range")
            v = min(max(v, low), high)
        return int(round(v)) if spec.attr in INT_ATTRS else v

    # --- messages ------------------------------------------------------------------------------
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
                self.status.mav = bool(replies)
                try:
                    r = self._table.run(head, arg.strip())
                except ScpiError as exc:
                    self.status.push_error(exc.code, exc.message)
                    continue
                if r is None:
                    continue
                r = r if isinstance(r, bytes) else r.encode()
                size += len(r) + 1
                if size > MAX_REPLY_BYTES:  # the rest of the message is not executed
                    self.status.push_error(-223, "Too much data;reply too long, message aborted")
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
