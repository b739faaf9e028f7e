"""The lock a process holds on a run directory for the whole of its session.

The journal's own lock covers only the scan loop, but a session writes meta.json before the
journal opens and after it closes (the session's end, then run.nc, metrics and the report). A
reader in another process (``status``) must be able to tell "a process is still working on this
run" from "the process that marked it running is gone" at every instant of that span, so the
session holds an advisory ``flock`` on the run directory itself from before its first write to
after its last. The kernel drops it when the process dies (SIGKILL included), which is what
makes a session still marked ``"running"`` without a holder a killed one.

A probe (:func:`held_by_another_process`) takes a shared lock for an instant; a session that
starts in that instant retries for :data:`ACQUIRE_WAIT_S` before it calls the directory busy, so
polling ``status`` never refuses a run.
"""

from __future__ import annotations

import fcntl
import os
import time
from pathlib import Path

from raptar_twin.errors import ScenarioError
from raptar_twin.run_layout import RunLayout

#: How long a session waits for a probe's instant to pass before it calls the directory busy.
ACQUIRE_WAIT_S = 2.0
_RETRY_S = 0.01
IN_USE = "in use by another running raptar-twin process"


def _open_dir(run_dir: Path) -> int:
    return os.open(run_dir, os.O_RDONLY | os.O_DIRECTORY | os.O_CLOEXEC)


class RunLock:
    """An exclusive lock on a run directory, created (empty, with its parents) when it does not
    exist yet; use as a context manager. The directories this lock created and nothing wrote
    into are removed again on release, so a refused run leaves no trace."""

    def __init__(self, run_dir: str | os.PathLike[str]) -> None:
        self.run_dir = Path(run_dir)
        self._fd: int | None = None
        self._created: list[Path] = []  # the directories this lock made, innermost first

    def acquire(self) -> RunLock:
        missing = [d for d in (self.run_dir, *self.run_dir.parents) if not d.exists()]
        self.run_dir.mkdir(parents=True, exist_ok=True)
        self._created = missing
        fd = _open_dir(self.run_dir)
        deadline = time.monotonic() + ACQUIRE_WAIT_S
        while True:
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
                break
            except BlockingIOError:
                if time.monotonic() >= deadline:
                    os.close(fd)
                    raise ScenarioError(str(self.run_dir), RunLayout.JOURNAL, IN_USE) from None
                time.sleep(_RETRY_S)
        self._fd = fd
        return self

    def release(self) -> None:
        if self._fd is None:
            return
        os.close(self._fd)  # also releases the flock
        self._fd = None
        for directory in self._created:  # a refused start wrote nothing: leave no trace
            try:
                directory.rmdir()  # only when empty
            except OSError:
                break

    def __enter__(self) -> RunLock:
        return self.acquire()

    def __exit__(self, *exc: object) -> None:
        self.release()


def held_by_another_process(run_dir: str | os.PathLike[str]) -> bool:
    """Whether a session (of another process, or another open of this one) holds the run
    directory's lock. Never waits."""
    try:
        fd = _open_dir(Path(run_dir))
    except OSError:
        return False
    try:
        fcntl.flock(fd, fcntl.LOCK_SH | fcntl.LOCK_NB)
    except BlockingIOError:
        return True
    finally:
        os.close(fd)  # releases the shared lock taken for the probe
    return False
