"""The IEEE 488.2 status model of the virtual PXA: error queue, event status and status byte.

Errors go to a 100-entry queue (then -350 "Queue overflow") and set the standard event status
bit of their class; ``*ESR?`` reads and clears the register, ``*STB?`` summarizes it with the
queue and MAV, ``*OPC`` sets bit 0 once the pending operation (the single-sweep sequence) is
done. The operation itself belongs to the sweep; this model only asks whether it is pending.
"""

from __future__ import annotations

from collections import deque
from typing import Protocol

from raptar_twin.backends.pxa.scpi_syntax import mask_arg

ERROR_QUEUE_LENGTH = 100
NO_ERROR = '+0,"No error"'
# IEEE 488.2 (11.5.1) standard event status register bits.
ESR_OPC, ESR_QUERY_ERROR, ESR_DEVICE_ERROR = 1, 4, 8
ESR_EXECUTION_ERROR, ESR_COMMAND_ERROR, ESR_PON = 16, 32, 128
# Status byte (IEEE 488.2 11.2; Keysight X-series: bit 2 = error/event queue not empty).
STB_ERROR_QUEUE, STB_MAV, STB_ESB, STB_MSS = 4, 16, 32, 64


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


class PendingOperation(Protocol):
    """What ``*OPC`` and ``*WAI`` wait for (the sweep sequence)."""

    def pending(self) -> bool: ...

    def wait(self) -> None: ...


class StatusModel:
    """Error queue and status registers; ``*ESE``/``*SRE`` survive ``*RST`` (IEEE 488.2 10.32)."""

    def __init__(self, operation: PendingOperation) -> None:
        self._operation = operation
        self.errors: deque[str] = deque()
        self.esr = ESR_PON  # power on
        self.ese = 0
        self.sre = 0
        self.opc_armed = False
        self.mav = False  # a reply of the current message is waiting

    def push_error(self, code: int, message: str) -> None:
        self.esr |= esr_bit(code)
        if len(self.errors) >= ERROR_QUEUE_LENGTH - 1:
            if len(self.errors) == ERROR_QUEUE_LENGTH - 1:
                self.errors.append('-350,"Queue overflow"')
                self.esr |= esr_bit(-350)
            return
        self.errors.append(f'{code:+d},"{message}"' if code > 0 else f'{code},"{message}"')

    def preset(self) -> None:
        """``*RST`` idles the operation-complete detection (IEEE 488.2 10.32)."""
        self.opc_armed = False

    def update_opc(self) -> None:
        if self.opc_armed and not self._operation.pending():
            self.esr |= ESR_OPC
            self.opc_armed = False

    # --- command handlers (arg, is_query) -> reply ---------------------------------------
    def cls(self, arg: str, query: bool) -> None:
        self.errors.clear()
        self.esr = 0
        self.opc_armed = False

    def opc(self, arg: str, query: bool) -> str | None:
        if not query:  # set ESR bit 0 once the pending sweeps are done (checked when status is read)
            self.opc_armed = True
            self.update_opc()
            return None
        self._operation.wait()
        return "1"

    def wai(self, arg: str, query: bool) -> None:
        self._operation.wait()

    def esr_query(self, arg: str, query: bool) -> str:
        self.update_opc()
        value, self.esr = self.esr, 0  # reading clears the register
        return str(value)

    def ese_cmd(self, arg: str, query: bool) -> str | None:
        if query:
            return str(self.ese)
        self.ese = mask_arg(arg)
        return None

    def sre_cmd(self, arg: str, query: bool) -> str | None:
        if query:
            return str(self.sre)
        self.sre = mask_arg(arg) & ~STB_MSS  # bit 6 of the enable register is ignored
        return None

    def stb_query(self, arg: str, query: bool) -> str:
        self.update_opc()
        stb = (STB_ERROR_QUEUE if self.errors else 0) | (STB_MAV if self.mav else 0)
        stb |= STB_ESB if self.esr & self.ese else 0
        stb |= STB_MSS if stb & self.sre else 0
        return str(stb)

    def next_error(self, arg: str, query: bool) -> str:
        return self.errors.popleft() if self.errors else NO_ERROR

    def all_errors(self, arg: str, query: bool) -> str:
        entries = list(self.errors) or [NO_ERROR]
        self.errors.clear()
        return ",".join(entries)
