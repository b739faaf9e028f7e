"""The virtual PXA on a raw SCPI socket (the transport a real X-series speaks on port 5025), so
the production driver talks to it through pyvisa-py exactly as to the instrument."""

from __future__ import annotations

import socket
import socketserver
import threading
import time

from raptar_twin.backends.pxa.emulator import VirtualPXA

#: Longest message line accepted (bytes); the driver's longest command is well under 1 kB. A longer
#: line is discarded up to its newline and queues -223 "Too much data" (memory stays bounded).
MAX_LINE_BYTES = 1 << 20
#: A client that completes no line for this long is disconnected (a crashed script's socket, a
#: client trickling bytes): the clock runs from its last whole line, not its last byte.
IDLE_TIMEOUT_S = 600.0
#: Concurrent clients served (one thread each). A client arriving when all are taken gets the
#: slot of the one that has gone longest without a whole line, once that is over
#: STALLED_AFTER_S; else it is refused at accept. Slow clients cannot lock everyone out.
MAX_CONNECTIONS = 32
STALLED_AFTER_S = 1.0
_RECV_BYTES = 65536


class _Handler(socketserver.BaseRequestHandler):
    def handle(self) -> None:
        server: _Server = self.server  # type: ignore[assignment]
        sock: socket.socket = self.request
        # Small, latency-bound messages: a client's Nagle waiting for our delayed ACK after
        # unanswered writes stalls ~40 ms per acquisition, so ACK at once (Linux re-arms per recv).
        sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        quickack = getattr(socket, "TCP_QUICKACK", None)
        buf = bytearray()
        discarding = False  # inside a line that exceeded MAX_LINE_BYTES
        try:
            while True:
                if quickack is not None:
                    sock.setsockopt(socket.IPPROTO_TCP, quickack, 1)
                # The deadline runs from the last whole line: bytes alone do not extend it.
                left_s = server.line_deadline(sock) - time.monotonic()
                if left_s <= 0.0:
                    return
                sock.settimeout(left_s)
                chunk = sock.recv(_RECV_BYTES)
                if not chunk:
                    return
                start = 0
                while True:
                    newline = chunk.find(b"\n", start)
                    if newline < 0:
                        break
                    if not discarding:
                        buf += chunk[start:newline]
                        self._answer(server, sock, bytes(buf))
                    server.made_progress(sock)
                    buf.clear()
                    discarding = False
                    start = newline + 1
                if not discarding:
                    buf += chunk[start:]
                    if len(buf) > MAX_LINE_BYTES:
                        buf.clear()
                        discarding = True
                        server.emulator.queue_error(-223, "Too much data;message line too long")
        except OSError:  # includes the idle timeout
            return

    @staticmethod
    def _answer(server: _Server, sock: socket.socket, line: bytes) -> None:
        emulator = server.emulator
        if not emulator.answering:
            return
        reply = emulator.handle(line.decode("ascii", errors="replace").rstrip("\r"))
        if reply is not None and emulator.answering:
            stall_s = server.take_stall()
            if stall_s and server.closing.wait(stall_s):
                return
            sock.sendall(reply + b"\n")


class _Server(socketserver.ThreadingTCPServer):
    daemon_threads = True
    allow_reuse_address = True
    request_queue_size = 128  # listen backlog: a burst of clients is accepted (or refused) fast

    def __init__(self, address, emulator: VirtualPXA, *, max_connections: int = MAX_CONNECTIONS,
                 idle_timeout_s: float = IDLE_TIMEOUT_S,
                 stalled_after_s: float = STALLED_AFTER_S) -> None:
        self.emulator = emulator
        self.max_connections = max_connections
        self.idle_timeout_s = idle_timeout_s
        self.stalled_after_s = stalled_after_s
        self._clients: dict[socket.socket, float] = {}  # -> monotonic time of its last line
        self._clients_lock = threading.Lock()
        self.closing = threading.Event()
        self._stall_s = 0.0
        super().__init__(address, _Handler)

    def stall_next_reply(self, stall_s: float) -> None:
        with self._clients_lock:
            self._stall_s = float(stall_s)

    def take_stall(self) -> float:
        with self._clients_lock:
            stall_s, self._stall_s = self._stall_s, 0.0
        return stall_s

    def verify_request(self, request, client_address) -> bool:
        """Admit a client below the connection cap, or in the place of the client that has
        gone longest without a whole line once that is over STALLED_AFTER_S (that one is
        disconnected); else refuse it (closed at once)."""
        now = time.monotonic()
        with self._clients_lock:
            if len(self._clients) >= self.max_connections:
                stalled, since = min(self._clients.items(), key=lambda item: item[1])
                if now - since < self.stalled_after_s:
                    return False
                del self._clients[stalled]
                try:
                    stalled.shutdown(socket.SHUT_RDWR)  # its handler sees EOF and ends
                except OSError:
                    pass
            self._clients[request] = now
            return True

    def made_progress(self, request) -> None:
        """A whole line from ``request``: its idle deadline starts again."""
        with self._clients_lock:
            if request in self._clients:
                self._clients[request] = time.monotonic()

    def line_deadline(self, request) -> float:
        """When ``request`` is disconnected unless it completes a line (monotonic time; now
        for a client already displaced)."""
        with self._clients_lock:
            since = self._clients.get(request)
        return time.monotonic() if since is None else since + self.idle_timeout_s

    def shutdown_request(self, request) -> None:
        with self._clients_lock:
            self._clients.pop(request, None)
        super().shutdown_request(request)

    @property
    def client_count(self) -> int:
        with self._clients_lock:
            return len(self._clients)

    def drop_clients(self) -> None:
        with self._clients_lock:
            for s in list(self._clients):
                try:
                    s.shutdown(socket.SHUT_RDWR)
                except OSError:
                    pass


class AnalyzerServer:
    """A running virtual PXA on a raw SCPI socket; use as a context manager or call close()."""

    def __init__(self, emulator: VirtualPXA, host: str = "127.0.0.1", port: int = 0, *,
                 idle_timeout_s: float = IDLE_TIMEOUT_S) -> None:
        self.emulator = emulator
        self._server = _Server((host, port), emulator, idle_timeout_s=idle_timeout_s)
        self.max_connections = self._server.max_connections
        self.host = host
        self.port = int(self._server.server_address[1])
        self._thread = threading.Thread(target=self._server.serve_forever, kwargs={"poll_interval": 0.05},
                                        name=f"virtual-pxa:{self.port}", daemon=True)
        self._thread.start()
        self._closed = False

    @property
    def resource_string(self) -> str:
        return f"TCPIP0::{self.host}::{self.port}::SOCKET"

    def stall_next_reply(self, stall_s: float) -> None:
        """Hold the next reply back for ``stall_s`` of wall time (a busy or hung instrument; a
        client that times out meanwhile should reconnect, the late reply goes to the old one)."""
        self._server.stall_next_reply(stall_s)

    def close(self) -> None:
        if self._closed:
            return
        self._closed = True
        self._server.closing.set()
        self._server.shutdown()
        self._server.drop_clients()
        self._server.server_close()
        self._thread.join(timeout=5.0)

    def __enter__(self) -> AnalyzerServer:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def serve_analyzer(emulator: VirtualPXA, host: str = "127.0.0.1", port: int = 0, *,
                   idle_timeout_s: float = IDLE_TIMEOUT_S) -> AnalyzerServer:
    """Serve ``emulator`` in a background thread (port 0 = an ephemeral port); a client that
    completes no line for ``idle_timeout_s`` is disconnected."""
    return AnalyzerServer(emulator, host, port, idle_timeout_s=idle_timeout_s)
