"""TCP reachability, the first lab-day check for both the robot (FCI) and the analyzer (SCPI)."""

from __future__ import annotations

import socket

#: Default time to reach the robot controller or the instrument (s).
CONNECT_TIMEOUT_S = 5.0


def tcp_connect_problem(host: str, port: int, timeout_s: float) -> tuple[bool, str] | None:
    """None when something accepts a TCP connection on host:port within ``timeout_s``; else
    (timed_out, one-line reason) so callers can word their own error."""
    try:
        with socket.create_connection((host, port), timeout=timeout_s):
            return None
    except socket.timeout:
        return True, f"no answer within {timeout_s:g} s"
    except OSError as exc:
        return False, exc.strerror or " ".join(str(exc).split())
