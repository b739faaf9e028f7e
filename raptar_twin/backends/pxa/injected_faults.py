"""Faults injected into the virtual PXA for tests and rehearsals.

A hung instrument (reads every message, never replies), malformed trace answers (a garbage
token, a truncated trace, a NaN or an absurd value) and a DUT that stops transmitting for a
while of lab time, drops to a lower output or drifts. The emulator asks these hooks at the
points where a real fault would show: before replying, when encoding a trace, and when a sweep
sequence starts.
"""

from __future__ import annotations

import math

from raptar_twin.backends.pxa.trace_encoding import encode_trace, real32_data

TRACE_FAULTS = ("garbage", "truncated", "nan", "huge")


class InjectedFaults:
    """The fault switches of one virtual PXA (test API of the emulator itself)."""

    def __init__(self) -> None:
        self.answering = True
        self._trace_fault: str | None = None
        self._trace_faults_left: int | None = None  # None: until switched off
        self._dut_off_pending_s: float | None = None
        self._dut_off_until_s = -math.inf  # lab time the DUT transmits again
        self._drop_pending: tuple[float, float] | None = None  # (level dB, duration s)
        self._drop = (0.0, -math.inf)  # (level dB, lab time it ends)
        self._drift_pending: float | None = None  # dB per s, from the next sequence on
        self._drift: tuple[float, float] | None = None  # (dB per s, lab time it began)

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

    def drop_dut(self, level_db: float, duration_s: float) -> None:
        """The DUT's output drops by ``level_db`` for ``duration_s`` of lab time from the next
        sweep sequence on (a radar module that reset into a low-power mode)."""
        self._drop_pending = (float(level_db), float(duration_s))

    def drift_dut(self, rate_db_per_s: float | None) -> None:
        """From the next sweep sequence on, the DUT's output drifts by ``rate_db_per_s`` of lab
        time; None: the drift ends at once (the output is nominal again)."""
        if rate_db_per_s is None:
            self._drift_pending, self._drift = None, None
        else:
            self._drift_pending = float(rate_db_per_s)

    # --- hooks the emulator calls ------------------------------------------------------------
    def sequence_started(self, start_s: float) -> None:
        """Pending DUT faults begin with the sweep sequence that starts at ``start_s``."""
        if self._dut_off_pending_s is not None:
            self._dut_off_until_s = start_s + self._dut_off_pending_s
            self._dut_off_pending_s = None
        if self._drop_pending is not None:
            level_db, duration_s = self._drop_pending
            self._drop = (level_db, start_s + duration_s)
            self._drop_pending = None
        if self._drift_pending is not None:
            self._drift = (self._drift_pending, start_s)
            self._drift_pending = None

    def dut_offset_db(self, sequence_start_s: float) -> float:
        """The injected change of the DUT's output (dB) in a sequence starting then."""
        level_db, until_s = self._drop
        offset = -level_db if sequence_start_s < until_s else 0.0
        if self._drift is not None:
            rate, began_s = self._drift
            offset += rate * max(sequence_start_s - began_s, 0.0)
        return offset

    def dut_silent(self, sequence_start_s: float) -> bool:
        return sequence_start_s < self._dut_off_until_s

    def trace_reply(self, values: list[float], data_format: str, byte_order: str) -> bytes | str:
        """The trace answer, corrupted as injected; one corrupted answer is counted."""
        fault = self._trace_fault
        reply = _corrupted_reply(fault, values, data_format, byte_order)
        if self._trace_faults_left is not None:
            self._trace_faults_left -= 1
            if self._trace_faults_left <= 0:
                self._trace_fault, self._trace_faults_left = None, None
        return reply


def _corrupted_reply(fault: str | None, values: list[float], data_format: str,
                     byte_order: str) -> bytes | str:
    v = list(values)
    if fault == "truncated":
        v = v[: max(1, len(v) // 2)]
    elif fault in ("nan", "huge") and v:
        v[len(v) // 2] = math.nan if fault == "nan" else 1e30
    if fault != "garbage":
        return encode_trace(v, data_format, byte_order)
    if data_format == "ASC":
        if not v:
            return ""
        text = [f"{x:.9E}" for x in v]
        text[len(text) // 2] = "-3.1E+01#!"
        return ",".join(text)
    return b"#9garbage" + real32_data(v, byte_order)


