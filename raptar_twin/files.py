"""Atomic whole-file writes: the one writer every run-directory file goes through.

A temp file next to the target (same directory, so the rename is atomic), written, flushed and
fsync'd, then ``os.replace``d over the target and the directory fsync'd. The temp file is
created with ``O_EXCL | O_NOFOLLOW`` and mode 0666 before the umask (not ``mkstemp``, whose
0600 would stick after the rename), so the final file gets 0644 under umask 022.

The writer replaces only what is a file of ours: a target that exists and is not a regular
file (a directory, a device, a FIFO, a symbolic link) is refused before anything is written,
since ``os.replace`` would turn a character device or a link into a regular file. A write the
file system fails (full, quota, read-only, an I/O error) is a :class:`StorageError` naming
the file, at once: nothing retries, nothing waits for space.

Temp files are named ``.NAME.PID.HEX.tmp``; a process killed between create and rename leaves
one, and :func:`remove_stale_temps` removes those whose process is gone (resume and report call
it). :func:`refuse_foreign_entries` keeps a run directory's writes inside it: a symbolic link in
it (``plots`` pointing elsewhere), a FIFO or a device is refused, not followed or read.
"""

from __future__ import annotations

import errno
import json
import os
import re
import secrets
import stat
from pathlib import Path
from typing import Any

from raptar_twin.errors import ScenarioError, StorageError

#: The errors of a file system that failed us (space, quota, read-only, the device): the
#: environment, not the input, so they are StorageError (exit 5), not bad input.
STORAGE_ERRNOS = frozenset({errno.ENOSPC, errno.EDQUOT, errno.EIO, errno.EROFS, errno.EFBIG})
_TEMP_NAME = re.compile(r"^\..+\.(\d+)\.[0-9a-f]{8}\.tmp$")
_WRITE_CHUNK_BYTES = 1 << 20


def storage_error(path: str | os.PathLike[str], exc: OSError) -> StorageError:
    """The StorageError of a failed write of ``path`` (its one-line message)."""
    return StorageError(str(path), f"cannot write: {exc.strerror or exc}")


def fsync_dir(directory: Path) -> None:
    """Make a rename/create in ``directory`` durable (no-op where unsupported)."""
    try:
        fd = os.open(directory, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


def file_kind(mode: int) -> str:
    """What a non-regular file is, for a message ("a directory", "a FIFO", ...)."""
    for test, name in ((stat.S_ISDIR, "a directory"), (stat.S_ISLNK, "a symbolic link"),
                       (stat.S_ISFIFO, "a FIFO"), (stat.S_ISCHR, "a character device"),
                       (stat.S_ISBLK, "a block device"), (stat.S_ISSOCK, "a socket")):
        if test(mode):
            return name
    return "not a regular file"


def check_output_path(path: str | os.PathLike[str]) -> Path:
    """``path`` when a write may replace it: missing, or a regular file (never followed)."""
    path = Path(path)
    try:
        mode = os.lstat(path).st_mode
    except FileNotFoundError:
        return path
    if not stat.S_ISREG(mode):
        raise ScenarioError(str(path), "<output>", f"is {file_kind(mode)}, not a regular file; "
                            "the writer replaces only files (give a file's path)")
    return path


def write_bytes_atomic(path: str | os.PathLike[str], data: bytes) -> Path:
    """Write ``data`` to a temp file next to ``path``, fsync it, then ``os.replace`` it."""
    path = check_output_path(path)
    if not path.name:
        raise ScenarioError(str(path), "<output>", "is a directory, not a file name")
    tmp = path.parent / f".{path.name}.{os.getpid()}.{secrets.token_hex(4)}.tmp"
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL | os.O_NOFOLLOW | os.O_CLOEXEC,
                     0o666)
        try:
            write_all(fd, data)
            os.fsync(fd)
        finally:
            os.close(fd)
        os.replace(tmp, path)
    except BaseException as exc:
        try:
            os.unlink(tmp)
        except OSError:
            pass
        if isinstance(exc, OSError) and exc.errno in STORAGE_ERRNOS:
            raise storage_error(path, exc) from None
        raise
    fsync_dir(path.parent)
    return path


def write_all(fd: int, data: bytes) -> None:
    """``os.write`` until every byte is written (a short write is not an error)."""
    view = memoryview(data)
    while view:
        written = os.write(fd, view[:_WRITE_CHUNK_BYTES])
        view = view[written:]


def write_text_atomic(path: str | os.PathLike[str], text: str) -> Path:
    """UTF-8 text through :func:`write_bytes_atomic` (no newline translation)."""
    return write_bytes_atomic(path, text.encode("utf-8"))


def write_json_atomic(path: str | os.PathLike[str], obj: Any) -> Path:
    """Pretty, key-sorted, strict JSON (NaN refused) through :func:`write_bytes_atomic`."""
    text = json.dumps(obj, indent=2, sort_keys=True, allow_nan=False, ensure_ascii=False)
    return write_text_atomic(path, text + "\n")


def _process_alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # someone else's process: alive
        return True
    return True


def remove_stale_temps(root: str | os.PathLike[str]) -> list[Path]:
    """Remove the temp files (``.NAME.PID.HEX.tmp``) under ``root`` whose process is gone (a
    writer killed between create and rename); a live process's are its own. Returns them."""
    removed = []
    for directory, subdirs, names in os.walk(root, followlinks=False):
        for name in names:
            match = _TEMP_NAME.match(name)
            if match is None or int(match.group(1)) == os.getpid() \
                    or _process_alive(int(match.group(1))):
                continue
            path = Path(directory) / name
            if stat.S_ISREG(os.lstat(path).st_mode):
                path.unlink()
                removed.append(path)
    return removed


def refuse_foreign_entries(root: str | os.PathLike[str], *, top_only: bool = False) -> None:
    """Refuse a directory tree with anything below ``root`` but directories and regular files
    (``root`` itself may be a link): a write through a symbolic link lands wherever it points,
    and reading a FIFO or a device in a run directory's place blocks or never ends.
    ``top_only``: ``root``'s own entries only (a new run's directory, which may hold anything
    of the user's below)."""
    for directory, subdirs, names in os.walk(root, followlinks=False):
        if top_only:
            subdirs_here, subdirs[:] = list(subdirs), []
        else:
            subdirs_here = subdirs
        for name in (*subdirs_here, *names):
            path = Path(directory) / name
            mode = os.lstat(path).st_mode
            if stat.S_ISLNK(mode):
                raise ScenarioError(str(path), "<run directory>", "is a symbolic link (to "
                                    f"{os.readlink(path)!r}); a run directory's files are its "
                                    "own: put the file or directory itself there")
            if not (stat.S_ISREG(mode) or stat.S_ISDIR(mode)):
                raise ScenarioError(str(path), "<run directory>", f"is {file_kind(mode)}; a run "
                                    "directory holds only files and directories")
