"""``run.rrd`` as this process writes it: rerun's encoded stream relayed into the file in Python.

rerun's file sink writes from a native thread: on a full disk it logs the error, its flush then
never completes and disconnecting waits for it forever, inside native code where no SIGINT or
SIGTERM handler runs (a run hung that way for minutes). So rerun writes into a FIFO instead
(:attr:`RecordingRelay.sink_path`, in a private temp directory), which this relay's thread
drains into ``run.rrd``: rerun's writes always complete, a failed write of the file is kept as
a :class:`~raptar_twin.errors.StorageError` naming it, and the recorder raises it at the next
point (:meth:`RecordingRelay.check`), so the run stops at once with the journal intact. After a
failure the relay keeps draining (and drops) what rerun sends, so nothing blocks.

``run.rrd`` is opened without following a link (one that is a link or a device is refused,
never written through) and truncated: a resumed run's recording starts over.
"""

from __future__ import annotations

import os
import shutil
import tempfile
import threading
from pathlib import Path

from raptar_twin.errors import StorageError
from raptar_twin.files import STORAGE_ERRNOS, check_output_path, storage_error, write_all

_PIPE_READ_BYTES = 1 << 16
#: How long close() waits for rerun to finish the stream (it has flushed by then).
CLOSE_TIMEOUT_S = 30.0


class RecordingRelay:
    """A FIFO for rerun's file sink and the thread that copies it into ``path``."""

    def __init__(self, path: str | os.PathLike[str]) -> None:
        self.path = check_output_path(Path(path))
        self.path.parent.mkdir(parents=True, exist_ok=True)
        flags = os.O_WRONLY | os.O_CREAT | os.O_TRUNC | os.O_NOFOLLOW | os.O_CLOEXEC
        try:
            self._out = os.open(self.path, flags, 0o666)
        except OSError as exc:
            raise (storage_error(self.path, exc) if exc.errno in STORAGE_ERRNOS else exc) \
                from None
        self._dir = tempfile.mkdtemp(prefix="raptar-rrd-")
        self.sink_path = os.path.join(self._dir, "run.rrd.fifo")
        os.mkfifo(self.sink_path, 0o600)
        self._failed: StorageError | None = None
        self._thread = threading.Thread(target=self._pump, name=f"rrd-relay:{self.path.name}",
                                        daemon=True)
        self._thread.start()

    def _pump(self) -> None:
        fd = os.open(self.sink_path, os.O_RDONLY | os.O_CLOEXEC)  # until the writer opens it
        try:
            while chunk := os.read(fd, _PIPE_READ_BYTES):
                if self._failed is None:
                    try:
                        write_all(self._out, chunk)
                    except OSError as exc:
                        self._failed = storage_error(self.path, exc)
        finally:
            os.close(fd)

    def check(self) -> None:
        """Raise the StorageError of a write of run.rrd that failed (no-op otherwise)."""
        if self._failed is not None:
            raise self._failed

    def close(self) -> None:
        """After the sink is disconnected: wait for the stream's end, make the file durable,
        remove the FIFO; raise the StorageError of a failed write (idempotent)."""
        if self._dir is None:
            return
        try:
            # A writer that never opened the FIFO leaves the thread waiting in open(): open it
            # here (non-blocking, the reader waits) and close it, which ends the stream.
            fd = os.open(self.sink_path, os.O_WRONLY | os.O_NONBLOCK)
            os.close(fd)
        except OSError:
            pass
        self._thread.join(CLOSE_TIMEOUT_S)
        try:
            if self._failed is None:
                os.fsync(self._out)
        except OSError as exc:
            self._failed = storage_error(self.path, exc)
        finally:
            os.close(self._out)
            shutil.rmtree(self._dir, ignore_errors=True)
            self._dir = None
        self.check()
