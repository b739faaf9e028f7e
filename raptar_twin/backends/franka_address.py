"""The real arm's address, ``franka://HOST``: parsed and checked without franky, so a station
file or a ``--robot`` flag is refused before anything connects."""

from __future__ import annotations

from dataclasses import dataclass
from urllib.parse import urlsplit

from raptar_twin.errors import ScenarioError

URL_SCHEME = "franka"
FCI_COMMAND_PORT = 1337  # libfranka's fixed command port (TCP); state/commands go over UDP


@dataclass(frozen=True)
class FrankaAddress:
    host: str
    port: int = FCI_COMMAND_PORT

    @property
    def url(self) -> str:
        return f"{URL_SCHEME}://{self.host}"


def parse_franka_url(url: str) -> FrankaAddress:
    """``franka://HOST`` or ``franka://HOST:1337`` -> address (ScenarioError naming ``--robot``).

    libfranka cannot use another port, so any other port is rejected rather than ignored.
    """
    parts = urlsplit(url)
    problem = None
    if parts.scheme != URL_SCHEME or not parts.hostname:
        problem = f"expected {URL_SCHEME}://HOST[:{FCI_COMMAND_PORT}], got {url!r}"
    elif parts.path not in ("", "/") or parts.query or parts.fragment:
        problem = f"expected {URL_SCHEME}://HOST[:{FCI_COMMAND_PORT}] without a path, got {url!r}"
    else:
        try:
            port = parts.port
        except ValueError:
            port = -1
        if port not in (None, FCI_COMMAND_PORT):
            problem = (f"libfranka always connects to port {FCI_COMMAND_PORT}; got {url!r} "
                       f"(use {URL_SCHEME}://{parts.hostname})")
    if problem:
        raise ScenarioError("<backends>", "robot", problem)
    return FrankaAddress(parts.hostname)
