"""How a scan is asked to stop from outside: :class:`StopRequest` and :class:`Terminated`.

A scan checks for a stop between two points, so a half-measured point is never journaled. The
request carries the exit code the session records in ``meta.json`` (the CLI's signal handler
sets 130 for SIGINT, 143 for SIGTERM), so the recorded exit and the process's exit code agree.
Any object with ``is_set()`` (a ``threading.Event``) also stops a scan; it records no exit code.
"""

from __future__ import annotations

import threading
from typing import Protocol

from raptar_twin.exit_codes import EXIT_SIGTERM


class StopRequest:
    """A request to stop before the next point, with the exit code to record for it."""

    def __init__(self) -> None:
        self._event = threading.Event()
        self.exit_code: int | None = None  # None: an API caller's own stop

    def set(self, exit_code: int | None = None) -> None:
        """Ask the scan to stop (from another thread or a signal handler)."""
        self.exit_code = exit_code
        self._event.set()

    def is_set(self) -> bool:
        return self._event.is_set()

    def wait(self, timeout_s: float | None = None) -> bool:
        """Block until the stop is requested or ``timeout_s`` passes; True once it is."""
        return self._event.wait(timeout_s)


class Terminated(Exception):
    """SIGTERM, turned into an exception so the run unwinds (journal closed, servers stopped).

    Not a :class:`~raptar_twin.errors.RaptarError`: nothing that handles the project's errors
    may swallow it on the way out.
    """

    exit_code = EXIT_SIGTERM  # what meta.json records for a run it stops


def stop_exit_code(exc: BaseException, stop: object) -> int | None:
    """The exit code a stopped session records: the exception's own (a second SIGTERM), else
    the stop request's; None when neither says (an API caller's own stop)."""
    if isinstance(exc, Terminated):
        return exc.exit_code
    return stop.exit_code if isinstance(stop, StopRequest) else None


class StopSignal(Protocol):
    """What a scan checks between two points: a :class:`StopRequest`, a ``threading.Event``."""

    def is_set(self) -> bool: ...
