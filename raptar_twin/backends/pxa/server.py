"""The virtual PXA on a raw SCPI socket (the transport a real X-series speaks on port 5025), so
the production driver talks to it through pyvisa-py exactly as to the instrument."""

from __future__ import annotations

import socket
import socketserver
import threading

from raptar_twin.backends.pxa.emulator import VirtualPXA


class _Handler(socketserver.BaseRequestHandler):
    def handle(self) -> None:
        server: _Server = self.server  # type: ignore[assignment]
        sock: socket.socket = self.request
        # Small, latency-bound messages: a client's Nagle waiting for our delayed ACK after
        # unanswered writes stalls ~40 ms per acquisition, so ACK at once (Linux re-arms per recv).
        sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        quickack = getattr(socket, "TCP_QUICKACK", None)
        server.track(sock, add=True)
        buf = b""
        try:
            while True:
                if quickack is not None:
                    sock.setsockopt(socket.IPPROTO_TCP, quickack, 1)
                chunk = sock.recv(65536)
                if not chunk:
                    return
                buf += chunk
                while b"\n" in buf:
                    line, buf = buf.split(b"\n", 1)
                    emulator = server.emulator
                    if not emulator.answering:
                        continue
                    reply = emulator.handle(line.decode("ascii", errors="replace").rstrip("\r"))
                    if reply is not None and emulator.answering:
                        sock.sendall(reply + b"\n")
        except OSError:
            return
        finally:
            server.track(sock, add=False)


class _Server(socketserver.ThreadingTCPServer):
    daemon_threads = True
    allow_reuse_address = True

    def __init__(self, address, emulator: VirtualPXA) -> None:
        self.emulator = emulator
        self._clients: set[socket.socket] = set()
        self._clients_lock = threading.Lock()
        super().__init__(address, _Handler)

    def track(self, sock: socket.socket, add: bool) -> None:
        with self._clients_lock:
            (self._clients.add if add else self._clients.discard)(sock)

    def drop_clients(self) -> None:
        with self._clients_lock:
            for s in list(self._clients):
                try:
                    s.shutdown(socket.SHUT_RDWR)
                except OSError:
                    pass


class AnalyzerServer:
    """A running virtual PXA on a raw SCPI socket; use as a context manager or call close()."""

    def __init__(self, emulator: VirtualPXA, host: str = "127.0.0.1", port: int = 0) -> None:
        self.emulator = emulator
        self._server = _Server((host, port), emulator)
        self.host = host
        self.port = int(self._server.server_address[1])
        self._thread = threading.Thread(target=self._server.serve_forever, kwargs={"poll_interval": 0.05},
                                        name=f"virtual-pxa:{self.port}", daemon=True)
        self._thread.start()
        self._closed = False

    @property
    def resource_string(self) -> str:
        return f"TCPIP0::{self.host}::{self.port}::SOCKET"

    def close(self) -> None:
        if self._closed:
            return
        self._closed = True
        self._server.shutdown()
        self._server.drop_clients()
        self._server.server_close()
        self._thread.join(timeout=5.0)

    def __enter__(self) -> AnalyzerServer:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def serve_analyzer(emulator: VirtualPXA, host: str = "127.0.0.1", port: int = 0) -> AnalyzerServer:
    """Serve ``emulator`` in a background thread (port 0 = an ephemeral port)."""
    return AnalyzerServer(emulator, host, port)
