"""Helpers of the adversarial CLI tests: what every file under a directory is (never following a
link), to check that a refusal changed nothing, and the one-line refusal itself."""

from __future__ import annotations

import os
import shutil
import stat
from pathlib import Path

#: A refusal is prompt: a command that blocks on a FIFO or reads a device would run into it.
REFUSAL_TIMEOUT_S = 60.0


def tree(root: Path) -> dict[str, tuple]:
    """Every entry under ``root`` (itself included) by relative path: a file's bytes, a link's
    target, a device's numbers, a directory or FIFO as such; links are never followed."""
    out: dict[str, tuple] = {}
    for directory, subdirs, names in os.walk(root, followlinks=False):
        for name in ("", *subdirs, *names):
            path = Path(directory) / name if name else Path(directory)
            rel = path.relative_to(root).as_posix()
            if rel in out:
                continue
            info = os.lstat(path)
            if stat.S_ISLNK(info.st_mode):
                out[rel] = ("link", os.readlink(path))
            elif stat.S_ISREG(info.st_mode):
                out[rel] = ("file", path.read_bytes())
            elif stat.S_ISCHR(info.st_mode) or stat.S_ISBLK(info.st_mode):
                out[rel] = ("device", stat.S_IFMT(info.st_mode), info.st_rdev)
            else:
                out[rel] = ("other", stat.S_IFMT(info.st_mode))
    return out


def refused(result, *needles: str) -> str:
    """The one stderr line of a refusal (exit 2, no traceback) holding every needle."""
    lines = [line for line in result.stderr.splitlines() if line.strip()]
    assert result.returncode == 2, result.stdout + result.stderr
    assert len(lines) == 1 and "Traceback" not in result.stderr, result.stderr
    for needle in needles:
        assert needle in lines[0], lines[0]
    return lines[0]


def copy_run(finished: Path, where: Path) -> Path:
    shutil.copytree(finished, where, symlinks=True)
    return where
