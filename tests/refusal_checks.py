"""What every refusal of bad input must show, checked the same way in every adversarial module:
exit code 2 (or the code given), exactly one line on stderr, no traceback, no numpy warning,
the named file and field in that line, and every file that existed before byte-identical."""

from __future__ import annotations

import hashlib
from pathlib import Path


def tree_hashes(*roots: Path) -> dict[str, str]:
    """SHA-256 of every regular file under ``roots`` (a root may be a file), by path."""
    out: dict[str, str] = {}
    for root in map(Path, roots):
        files = [root] if root.is_file() else sorted(p for p in root.rglob("*") if p.is_file())
        for path in files:
            out[str(path)] = hashlib.sha256(path.read_bytes()).hexdigest()
    return out


def assert_one_line(result, *needles: str, code: int = 2) -> str:
    """The refusal's single stderr line, once it meets the rules above (``needles``: text it
    must contain)."""
    err = result.stderr
    assert result.returncode == code, f"exit {result.returncode}: {result.stdout}{err}"
    assert "Traceback" not in err and "Warning" not in err, err
    assert err.count("\n") == 1 and err.endswith("\n"), err
    for needle in needles:
        assert needle in err, f"{needle!r} not in {err!r}"
    return err.strip()


def assert_untouched(before: dict[str, str], *roots: Path) -> None:
    """No file under ``roots`` was changed, removed or added since ``before``."""
    assert tree_hashes(*roots) == before
