"""The virtual PXA's socket server stays bounded: a 100 MB line, a message asking for 100
traces of 100001 points, and 1,000 idle connections neither grow memory by 100 MB nor stop it
from answering ``*IDN?`` at once afterwards; each excess is reported as an SCPI error."""

from __future__ import annotations

import resource
import socket
import threading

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


def test_idle_connections_are_capped_and_the_server_still_answers(server):
    threads_before = threading.active_count()
    idle = []
    try:
        for _ in range(IDLE_CLIENTS):
            idle.append(socket.create_connection((server.host, server.port), timeout=5.0))
        # Refused clients are closed by the server: reading gives EOF (or a reset).
        refused = 0
        for sock in idle[-10:]:
            try:
                refused += sock.recv(1) == b""
            except ConnectionResetError:
                refused += 1
        assert refused == 10
        assert threading.active_count() - threads_before <= MAX_CONNECTIONS
    finally:
        for sock in idle:
            sock.close()
    with _client(server) as sock:
        assert _ask(sock, b"*IDN?\n").startswith(b"Keysight")
