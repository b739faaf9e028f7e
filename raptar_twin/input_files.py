"""Reading an input file: a regular file only, and never more than its bound.

A FIFO blocks ``open()`` until someone writes to it, and a character device (/dev/zero,
/dev/urandom) never ends, so every input the tool reads by name (scenario, mesh, pattern,
reference, journal, station) goes through :func:`read_input_bytes`: opened non-blocking (a
FIFO opens at once), checked with ``fstat`` on the open descriptor (so a symbolic link to a
device is caught too, and the file checked is the file read), then read up to its bound and
refused past it. Each refusal is a :class:`~raptar_twin.errors.ScenarioError` naming the file.
"""

from __future__ import annotations

import os
import stat
from pathlib import Path

from raptar_twin.errors import ScenarioError
from raptar_twin.files import file_kind

_READ_CHUNK_BYTES = 1 << 20


def read_input_bytes(path: str | os.PathLike[str], max_bytes: int, *, field: str = "<file>",
                     what: str = "file", head: bool = False) -> bytes:
    """The bytes of the regular file ``path``, at most ``max_bytes`` of them (``head``: its
    first ``max_bytes``, however long it is). ``what`` names the kind of file in a refusal
    ("mesh file"); OSError (missing, no permission, a symbolic link loop) passes through for
    the caller to name."""
    fd = os.open(path, os.O_RDONLY | os.O_NONBLOCK | os.O_NOCTTY | os.O_CLOEXEC)
    try:
        info = os.fstat(fd)
        if not stat.S_ISREG(info.st_mode):
            raise ScenarioError(str(path), field, f"is {file_kind(info.st_mode)}, not a "
                                f"regular {what}")
        if info.st_size > max_bytes and not head:
            raise _too_large(path, field, what, max_bytes)
        os.set_blocking(fd, True)
        chunks, total = [], 0
        while chunk := os.read(fd, min(_READ_CHUNK_BYTES, max_bytes + 1 - total)):
            chunks.append(chunk)
            total += len(chunk)
            if total > max_bytes:  # grew while being read
                if head:
                    break
                raise _too_large(path, field, what, max_bytes)
        return b"".join(chunks)[:max_bytes]
    finally:
        os.close(fd)


def check_input_file(path: str | os.PathLike[str], *, field: str = "<file>",
                     what: str = "file") -> Path:
    """``path`` when it is a regular file (following links, as a read would), else a refusal
    naming it: for readers (a library's) that open the file themselves."""
    path = Path(path)
    try:
        mode = os.stat(path).st_mode
    except FileNotFoundError:
        raise ScenarioError(str(path), field, "file not found") from None
    except OSError as exc:
        raise ScenarioError(str(path), field, f"cannot read: {exc.strerror or exc}") from None
    if not stat.S_ISREG(mode):
        raise ScenarioError(str(path), field, f"is {file_kind(mode)}, not a regular {what}")
    return path


def _too_large(path, field: str, what: str, max_bytes: int) -> ScenarioError:
    return ScenarioError(str(path), field, f"larger than {max_bytes} bytes; not a {what} "
                         "this tool reads")
