"""The library's log during one ``raptar-twin`` command: ``-v`` / ``--log-level LEVEL`` and
``--log-file FILE`` (the campaign's steps at INFO, the analyzer's SCPI exchange at DEBUG).
"""

from __future__ import annotations

import argparse
import contextlib
import errno
import logging
import os
import sys
from pathlib import Path

from raptar_twin.cli.inputs import CLI
from raptar_twin.errors import ScenarioError
from raptar_twin.files import STORAGE_ERRNOS, storage_error

LOG_LEVELS = ("DEBUG", "INFO", "WARNING", "ERROR", "CRITICAL")
LOG_FORMAT = "%(asctime)s.%(msecs)03dZ %(levelname)s %(name)s: %(message)s"
LOG_DATE_FORMAT = "%Y-%m-%dT%H:%M:%S"
LIBRARY_LOGGER = "raptar_twin"
log = logging.getLogger("raptar_twin.cli")


def _log_level(args: argparse.Namespace) -> int:
    name = getattr(args, "log_level", None)
    if name is None:
        return {0: logging.WARNING, 1: logging.INFO}.get(getattr(args, "verbose", 0),
                                                         logging.DEBUG)
    if name.upper() not in LOG_LEVELS:
        from raptar_twin.errors import unknown_choice

        raise ScenarioError(CLI, "--log-level", unknown_choice("log level", name, LOG_LEVELS))
    return getattr(logging, name.upper())


def _log_file_handler(value: str) -> logging.Handler:
    """The --log-file handler, refused in one line before anything is written."""
    path = Path(value)
    if path.is_dir():
        raise ScenarioError(CLI, "--log-file", f"{value} is a directory; give a file")
    if not path.parent.is_dir():
        raise ScenarioError(CLI, "--log-file", f"{value}: directory {path.parent} does not "
                            "exist")
    try:
        # Non-blocking open: a FIFO nobody reads is refused (ENXIO) instead of waiting forever.
        fd = os.open(path, os.O_WRONLY | os.O_APPEND | os.O_CREAT | os.O_NONBLOCK | os.O_CLOEXEC,
                     0o666)
    except OSError as exc:
        reason = "a FIFO nobody reads" if exc.errno == errno.ENXIO else exc.strerror or exc
        raise ScenarioError(CLI, "--log-file", f"cannot write {value}: {reason}") from None
    os.set_blocking(fd, True)
    return _LogFileHandler(path, open(fd, "a", encoding="utf-8", closefd=True))


class _LogFileHandler(logging.StreamHandler):
    """--log-file. A write the file system fails (a full disk) stops the command as any failed
    write does (StorageError, exit 5), once; later records are dropped, not retried, and
    logging's own traceback on stderr never appears."""

    def __init__(self, path: Path, stream) -> None:
        super().__init__(stream)
        self.path = path
        self._failed = False

    def emit(self, record: logging.LogRecord) -> None:
        if not self._failed:
            super().emit(record)

    def handleError(self, record: logging.LogRecord) -> None:
        exc = sys.exc_info()[1]
        if isinstance(exc, OSError) and exc.errno in STORAGE_ERRNOS:
            self._failed = True
            raise storage_error(self.path, exc) from None
        super().handleError(record)

    def close(self) -> None:
        try:
            if not self._failed:
                self.flush()
        finally:
            try:
                self.stream.close()
            except OSError:
                pass
            super().close()


@contextlib.contextmanager
def library_logging(args: argparse.Namespace):
    """The library's log for one command: to --log-file at the chosen level (stderr then shows
    warnings only), else to stderr. Undone afterwards, so main() can be called again."""
    import time

    level = _log_level(args)
    file_value = getattr(args, "log_file", None)
    handlers: list[logging.Handler] = []
    if file_value is not None:
        handlers.append(_log_file_handler(file_value))
        handlers[-1].setLevel(level)
    console = logging.StreamHandler(sys.stderr)
    console.setLevel(logging.WARNING if file_value is not None else level)
    handlers.append(console)
    formatter = logging.Formatter(LOG_FORMAT, LOG_DATE_FORMAT)
    formatter.converter = time.gmtime  # UTC, as the journal's wall-clock stamps
    library = logging.getLogger(LIBRARY_LOGGER)
    previous_level, previous_propagate = library.level, library.propagate
    library.propagate = False  # a dependency's root handler would print the DEBUG trace too
    for handler in handlers:
        handler.setFormatter(formatter)
        library.addHandler(handler)
    library.setLevel(min(h.level for h in handlers))
    log.info("raptar-twin %s", " ".join(args.command_line))
    try:
        yield
    except BaseException as exc:
        log.info("ended by %s: %s", type(exc).__name__, exc)
        raise
    finally:
        for handler in handlers:
            library.removeHandler(handler)
            handler.close()
        library.setLevel(previous_level)
        library.propagate = previous_propagate
