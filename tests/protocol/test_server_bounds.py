"""The virtual PXA's socket server stays bounded: a 100 MB line, a message asking for 100
traces of 100001 points, and 1,000 idle connections neither grow memory by 100 MB nor stop it
from answering ``*IDN?`` at once afterwards; each excess is reported as an SCPI error. Slow
clients (a byte a second, never a whole line) cannot hold every slot, and the idle timeout
runs from a connection's last whole line, not its last byte."""

from __future__ import annotations

import resource
import selectors
import socket
import threading
import time

import numpy as np
import pytest

from raptar_twin.backends.clock import SimClock
from raptar_twin.backends.pxa.emulator import (
    MAX_REPLY_BYTES,
    StaticPoseSource,
    VirtualPXA,
)
from raptar_twin.backends.pxa.server import (
    MAX_CONNECTIONS,
    MAX_LINE_BYTES,
    serve_analyzer,
)
from raptar_twin.rf import build_rf_model

from .conftest import probe_on_boresight

GROWTH_LIMIT_BYTES = 100 << 20
LINE_BYTES = 100 << 20
IDLE_CLIENTS = 1000
SOCKET_TIMEOUT_S = 30.0
SLOW_CLIENTS = 40


@pytest.fixture
def server():
    emulator = VirtualPXA(build_rf_model(), StaticPoseSource(*probe_on_boresight(0.05)),
                          SimClock(), np.random.default_rng(0))
    srv = serve_analyzer(emulator)
    yield srv
    srv.close()


def _peak_rss_bytes() -> int:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024  # Linux reports kB


def _client(srv) -> socket.socket:
    sock = socket.create_connection((srv.host, srv.port), timeout=SOCKET_TIMEOUT_S)
    sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
    return sock


def _ask(sock: socket.socket, message: bytes) -> bytes:
    sock.sendall(message)
    out = bytearray()
    while not out.endswith(b"\n"):
        chunk = sock.recv(1 << 20)
        assert chunk, "server closed the connection"
        out += chunk
    return bytes(out)


def test_a_100_mb_line_is_discarded_with_an_error_and_memory_stays_bounded(server):
    before = _peak_rss_bytes()
    with _client(server) as sock:
        block = b"A" * (1 << 20)
        for _ in range(LINE_BYTES // len(block)):
            sock.sendall(block)
        assert _ask(sock, b"\n*IDN?\n").startswith(b"Keysight")
        assert _ask(sock, b":SYST:ERR?\n").startswith(b'-223,"Too much data')
        assert _ask(sock, b":SYST:ERR?\n").startswith(b'+0,"No error"')
    assert _peak_rss_bytes() - before < GROWTH_LIMIT_BYTES
    assert LINE_BYTES > 50 * MAX_LINE_BYTES


def test_a_reply_of_100_large_traces_is_capped_with_an_error(server):
    before = _peak_rss_bytes()
    with _client(server) as sock:
        sock.sendall(b":FORM:DATA ASC;:SWE:POIN 100001;:INIT:CONT 0;:INIT:IMM\n")
        assert _ask(sock, b"*OPC?\n").strip() == b"1"
        reply = _ask(sock, b";".join([b":TRAC:DATA? TRACE1"] * 100) + b"\n")
        assert 0 < len(reply) <= MAX_REPLY_BYTES + 1
        assert reply.count(b";") < 99  # the message was cut, not answered in full
        assert _ask(sock, b":SYST:ERR?\n").startswith(b'-223,"Too much data')
        assert _ask(sock, b"*IDN?\n").startswith(b"Keysight")
    assert _peak_rss_bytes() - before < GROWTH_LIMIT_BYTES


def _closed_by_server(sockets, wait_s: float) -> int:
    """How many of ``sockets`` the server closed (EOF or reset) within ``wait_s``."""
    closed = 0
    with selectors.DefaultSelector() as sel:
        for sock in sockets:
            sel.register(sock, selectors.EVENT_READ)
        deadline = time.monotonic() + wait_s
        while (left := deadline - time.monotonic()) > 0 and sel.get_map():
            for key, _ in sel.select(left):
                sel.unregister(key.fileobj)
                try:
                    closed += key.fileobj.recv(1) == b""
                except ConnectionResetError:
                    closed += 1
    return closed


def test_idle_connections_are_capped_and_the_server_still_answers(server):
    threads_before = threading.active_count()
    idle = []
    try:
        for _ in range(IDLE_CLIENTS):
            idle.append(socket.create_connection((server.host, server.port), timeout=5.0))
        # Refused and displaced clients are closed by the server; at most the cap stay open.
        assert _closed_by_server(idle, 5.0) >= IDLE_CLIENTS - MAX_CONNECTIONS
        assert threading.active_count() - threads_before <= MAX_CONNECTIONS + 2
    finally:
        for sock in idle:
            sock.close()
    with _client(server) as sock:
        assert _ask(sock, b"*IDN?\n").startswith(b"Keysight")


def _trickle(clients, stop: threading.Event, period_s: float) -> None:
    """Every client sends one more byte of a line it never ends, every ``period_s``."""
    while not stop.wait(period_s):
        for sock in clients:
            try:
                sock.send(b"*")
            except OSError:
                pass


def test_slow_clients_cannot_lock_out_a_normal_one():
    """40 clients each sending a byte a second (never a whole line) against 32 slots: a
    normal client still gets its *IDN? answer within 2 s, every time it asks."""
    emulator = VirtualPXA(build_rf_model(), StaticPoseSource(*probe_on_boresight(0.05)),
                          SimClock(), np.random.default_rng(0))
    stop = threading.Event()
    with serve_analyzer(emulator) as srv:
        slow = [socket.create_connection((srv.host, srv.port), timeout=5.0)
                for _ in range(SLOW_CLIENTS)]
        trickler = threading.Thread(target=_trickle, args=(slow, stop, 1.0), daemon=True)
        trickler.start()
        try:
            time.sleep(2.5)  # every slot taken, the slow ones stalled for over a second
            assert SLOW_CLIENTS > MAX_CONNECTIONS
            for _ in range(3):
                t0 = time.monotonic()
                with socket.create_connection((srv.host, srv.port), timeout=2.0) as sock:
                    assert _ask(sock, b"*IDN?\n").startswith(b"Keysight")
                assert time.monotonic() - t0 < 2.0
                time.sleep(1.2)  # the slow ones reconnect nothing: they only trickle
        finally:
            stop.set()
            trickler.join(5.0)
            for sock in slow:
                sock.close()


def test_the_idle_timeout_runs_from_the_last_whole_line_not_the_last_byte():
    """A client trickling a byte every 0.2 s is disconnected when idle_timeout_s has passed
    since its last whole line; one that sends whole lines stays."""
    emulator = VirtualPXA(build_rf_model(), StaticPoseSource(*probe_on_boresight(0.05)),
                          SimClock(), np.random.default_rng(0))
    timeout_s = 1.5
    with serve_analyzer(emulator, idle_timeout_s=timeout_s) as srv:
        with _client(srv) as trickling, _client(srv) as talking:
            t0 = time.monotonic()
            assert _ask(trickling, b"*IDN?\n").startswith(b"Keysight")
            closed_at = None
            while time.monotonic() - t0 < 3 * timeout_s:
                assert _ask(talking, b"*IDN?\n").startswith(b"Keysight")
                try:
                    trickling.send(b"*")
                    trickling.settimeout(0.2)
                    if trickling.recv(1) == b"":
                        closed_at = time.monotonic() - t0
                        break
                except TimeoutError:
                    continue
                except (BrokenPipeError, ConnectionResetError):
                    closed_at = time.monotonic() - t0
                    break
            assert closed_at is not None, "bytes alone kept the connection alive"
            assert timeout_s - 0.1 < closed_at < timeout_s + 1.0
            assert _ask(talking, b"*IDN?\n").startswith(b"Keysight")
