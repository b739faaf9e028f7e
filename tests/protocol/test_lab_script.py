"""A measurement the way a lab engineer scripts it: a plain socket to port 5025, short forms,
compound messages, a single sweep, a marker peak search and a binary trace decoded with struct.
Nothing from the driver: what the virtual PXA answers here is what such a script reads."""

from __future__ import annotations

import socket
import struct

import pytest

from raptar_twin.backends.pxa.emulator import standalone_emulator
from raptar_twin.backends.pxa.server import serve_analyzer

CENTER_HZ = 60.5e9
SPAN_HZ = 20e6
RBW_HZ = 1e6
POINTS = 1001
MARKER_TOL_DB = 0.01


class Pxa:
    """What lab scripts wrap around a socket: write a line, read a line or an IEEE block."""

    def __init__(self, host: str, port: int) -> None:
        self.sock = socket.create_connection((host, port), timeout=10.0)
        self.buf = b""

    def write(self, command: str) -> None:
        self.sock.sendall(command.encode("ascii") + b"\n")

    def _fill(self, n: int) -> None:
        while len(self.buf) < n:
            chunk = self.sock.recv(65536)
            assert chunk, "instrument closed the connection"
            self.buf += chunk

    def _take(self, n: int) -> bytes:
        self._fill(n)
        out, self.buf = self.buf[:n], self.buf[n:]
        return out

    def query(self, command: str) -> str:
        self.write(command)
        while b"\n" not in self.buf:
            self._fill(len(self.buf) + 1)
        line, _, self.buf = self.buf.partition(b"\n")
        return line.decode("ascii")

    def query_block(self, command: str) -> bytes:
        """#<digits><length><data>\\n (IEEE 488.2 definite-length arbitrary block)."""
        self.write(command)
        assert self._take(1) == b"#"
        digits = int(self._take(1))
        length = int(self._take(digits))
        data = self._take(length)
        assert self._take(1) == b"\n"
        return data

    def close(self) -> None:
        self.sock.close()


@pytest.fixture
def pxa():
    server = serve_analyzer(standalone_emulator(seed=3))  # noise on: a real-looking noisy sweep
    client = Pxa(server.host, server.port)
    yield client
    client.close()
    server.close()


def test_lab_script_single_sweep_marker_peak_and_binary_trace(pxa):
    assert pxa.query("*IDN?").startswith("Keysight Technologies,N9030B")
    pxa.write("*RST")
    pxa.write("*CLS")
    pxa.write(":INIT:CONT OFF")
    pxa.write(":SENS:FEED EMIX;:SENS:MIX:BAND V")
    pxa.write(":FREQ:CENT 60.5 GHz;SPAN 20 MHz")  # SPAN continues the :FREQ path
    pxa.write(":BAND 1 MHz")
    pxa.write(":BWID:VID 1 MHz")
    pxa.write(":SWE:POIN 1001")
    assert float(pxa.query(":FREQ:CENT?")) == CENTER_HZ
    assert float(pxa.query(":FREQ:SPAN?")) == SPAN_HZ
    assert float(pxa.query(":BAND?")) == RBW_HZ
    assert pxa.query(":TRAC1:TYPE?") == "WRIT"  # preset: clear/write, one sweep per :INIT

    pxa.write(":INIT:IMM;*WAI")
    assert pxa.query("*OPC?") == "1"
    pxa.write(":CALC:MARK1:MAX")
    peak_hz = float(pxa.query(":CALC:MARK1:X?"))
    peak_dbm = float(pxa.query(":CALC:MARK1:Y?"))
    assert peak_hz == pytest.approx(CENTER_HZ, abs=RBW_HZ / 5)
    assert -40.0 < peak_dbm < -10.0  # 5 cm above the DUT on boresight

    pxa.write(":CALC:MARK1:MAX:NEXT")  # the highest noise peak below the tone
    next_hz, next_dbm = (float(v) for v in pxa.query(":CALC:MARK1:X?;Y?").split(";"))
    assert next_dbm < peak_dbm - 20.0 and abs(next_hz - CENTER_HZ) > RBW_HZ

    pxa.write(":FORM REAL,32")
    pxa.write(":FORM:BORD SWAP")
    assert pxa.query(":FORM?") == "REAL,32" and pxa.query(":FORM:BORD?") == "SWAP"
    data = pxa.query_block(":TRAC? TRACE1")
    assert len(data) == 4 * POINTS
    trace = struct.unpack(f"<{POINTS}f", data)  # SWAPped = little-endian
    top = max(range(POINTS), key=trace.__getitem__)
    freq_hz = CENTER_HZ - SPAN_HZ / 2 + SPAN_HZ * top / (POINTS - 1)
    assert trace[top] == pytest.approx(peak_dbm, abs=MARKER_TOL_DB)
    assert freq_hz == pytest.approx(peak_hz, abs=1.0)
    assert freq_hz == pytest.approx(CENTER_HZ, abs=RBW_HZ / 5)
    # the same trace in the instrument's default byte order (big-endian)
    pxa.write(":FORM:BORD NORM")
    assert struct.unpack(f">{POINTS}f", pxa.query_block(":TRAC:DATA? TRACE1")) == trace

    assert pxa.query(":SYST:ERR:ALL?") == '+0,"No error"'
    assert int(pxa.query("*ESR?")) & 32 == 0

    pxa.write(":FREQ:CENTRE 60.5 GHz")  # British spelling: not SCPI
    assert int(pxa.query("*STB?")) & 4  # error queue not empty
    esr = int(pxa.query("*ESR?"))
    assert esr & 32, esr  # command error
    assert int(pxa.query("*ESR?")) == 0  # *ESR? cleared it
    assert pxa.query(":SYST:ERR?") == '-113,"Undefined header"'
    assert pxa.query(":SYST:ERR?") == '+0,"No error"'
