"""Signals during a ``raptar-twin`` command: SIGINT / SIGTERM stop a scan between two points,
a second one at once; either way the journal stays intact and the exit code is 130 / 143.
"""

from __future__ import annotations

import argparse
import contextlib
import signal
import sys

from raptar_twin.campaign.stop_request import StopRequest, Terminated
from raptar_twin.exit_codes import EXIT_OTHER, EXIT_SIGINT, EXIT_SIGTERM


class StopBetweenPoints:
    """SIGINT / SIGTERM during a scan: the first one lets the point in progress finish and stops
    before the next (a half-measured point is never journaled); a second one stops at once."""

    def __init__(self) -> None:
        self.request = StopRequest()  # its exit code is what meta.json records for the stop
        self.signal_name = ""

    @property
    def exit_code(self) -> int:
        return EXIT_OTHER if self.request.exit_code is None else self.request.exit_code

    def _handle(self, signum, frame) -> None:
        if self.request.is_set():  # asked twice: do not wait for the point
            raise KeyboardInterrupt() if signum == signal.SIGINT else Terminated()
        self.signal_name = signal.Signals(signum).name
        self.request.set(EXIT_SIGINT if signum == signal.SIGINT else EXIT_SIGTERM)
        print(f"\n{self.signal_name}: stopping after the point in progress (again: at once)",
              file=sys.stderr)

    @contextlib.contextmanager
    def installed(self):
        try:
            previous = {s: signal.signal(s, self._handle) for s in (signal.SIGINT, signal.SIGTERM)}
        except ValueError:  # not the main thread (an embedding application): no handlers
            yield
            return
        try:
            yield
        finally:
            for s, handler in previous.items():
                signal.signal(s, handler)


def raise_terminated(signum, frame) -> None:
    raise Terminated()


def interrupted(args: argparse.Namespace, what: str, code: int) -> int:
    hint = str(getattr(args, "resume_hint", None) or "")  # empty before a journal exists
    tail = f"; the journal is intact: resume with {hint}" if hint else ""
    print(f"\nerror: interrupted by {what}{tail}", file=sys.stderr)
    return code
