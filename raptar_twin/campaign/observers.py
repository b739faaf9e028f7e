"""Progress reporting for long loops (scan, dry-run plan, preflight): one bar, on tqdm.

tqdm draws a terminal bar on stderr (stdout stays for results) and a widget in a Jupyter
notebook. By default the bar shows only where someone watches: stderr is a terminal, or the code
runs in a notebook kernel; piped or captured output stays clean. While a bar is drawn, the
library's console log goes through tqdm (its logging redirect), so a ``-v`` line is printed
above the bar instead of breaking into it.
"""

from __future__ import annotations

import contextlib
import logging
import sys
from typing import Any

from raptar_twin.backends.protocols import Clock, ScanObserverBase
from raptar_twin.records import TERMINAL_STATUSES, PointRecord


#: The logger whose console output a bar redirects: the package's (the CLI's handlers sit there).
LIBRARY_LOGGER = "raptar_twin"


def _redirected_console_log(tqdm_class: Any) -> contextlib.ExitStack:
    """The library's console handlers replaced by tqdm's (lines written above the bar), each at
    its handler's level (tqdm's redirect would leave them at NOTSET: a DEBUG log file would
    then print DEBUG on the console as well); undone on close."""
    from tqdm.contrib.logging import logging_redirect_tqdm

    logger = logging.getLogger(LIBRARY_LOGGER)
    before = list(logger.handlers)
    console = [h for h in before if isinstance(h, logging.StreamHandler)
               and h.stream in (sys.stdout, sys.stderr)]
    stack = contextlib.ExitStack()
    stack.enter_context(logging_redirect_tqdm(loggers=[logger], tqdm_class=tqdm_class))
    for handler in logger.handlers:
        if handler not in before and console:
            handler.setLevel(console[0].level)
    return stack


def progress_wanted() -> bool:
    """True when a human is likely watching: stderr is a TTY or a Jupyter kernel is running."""
    return sys.stderr.isatty() or "ipykernel" in sys.modules


class ProgressBar:
    """A tqdm bar over ``total`` steps; ``enabled=None`` decides by :func:`progress_wanted`."""

    def __init__(self, total: int, *, initial: int = 0, desc: str = "",
                 enabled: bool | None = None, unit: str = "pt") -> None:
        self.enabled = progress_wanted() if enabled is None else enabled
        self._bar: Any = None
        self._redirect: contextlib.ExitStack | None = None
        if self.enabled:
            from tqdm.auto import tqdm

            self._bar = tqdm(total=total, initial=initial, desc=desc, unit=unit,
                             file=sys.stderr, dynamic_ncols=True, leave=True)
            self._redirect = _redirected_console_log(tqdm)

    def update(self, n: int = 1, **postfix: Any) -> None:
        if self._bar is not None:
            if postfix:
                self._bar.set_postfix(postfix, refresh=False)
            self._bar.update(n)

    def step_to(self, done: int, total: int | None = None) -> None:
        """Move to ``done`` of ``total`` (for ``progress(done, total)`` callbacks)."""
        if self._bar is not None:
            if total is not None and total != self._bar.total:
                self._bar.total = total
            self._bar.update(done - self._bar.n)

    def close(self) -> None:
        if self._bar is not None:
            self._bar.close()
            self._bar = None
        if self._redirect is not None:
            self._redirect.close()
            self._redirect = None

    def __enter__(self) -> ProgressBar:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


class ScanProgress(ScanObserverBase):
    """Scan observer: points done, the last status, and the remaining *lab* time estimated from
    the clock (simulated on the twin), next to tqdm's wall-time ETA."""

    def __init__(self, total: int, done: int, clock: Clock, *, enabled: bool | None = None,
                 desc: str = "scan") -> None:
        self.total, self.done, self.clock = total, done, clock
        self.lab_started_s = clock.now_s()
        self.session_done = 0
        self.bar = ProgressBar(total, initial=done, desc=desc, enabled=enabled)

    def on_point(self, record: PointRecord, motion: Any) -> None:
        if record.status not in TERMINAL_STATUSES:  # a fault: the point is tried again
            self.bar.update(0, status=f"fault at {record.index}")
            return
        self.done += 1
        self.session_done += 1
        lab_s = self.clock.now_s() - self.lab_started_s
        left = self.total - self.done
        self.bar.update(1, status=record.status,
                        lab_left_min=f"{lab_s / self.session_done * left / 60:.1f}")
        if self.done >= self.total:
            self.bar.close()

    def close(self) -> None:
        self.bar.close()
