"""Run the real ``raptar-twin`` entry point in a subprocess."""

from __future__ import annotations

import subprocess
import sys


def run_cli(*args: str, timeout_s: float = 600.0, **kwargs) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "raptar_twin", *map(str, args)],
                          capture_output=True, text=True, timeout=timeout_s, **kwargs)
