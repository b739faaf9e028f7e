"""Run the real ``raptar-twin`` entry point in a subprocess."""

from __future__ import annotations

import subprocess
import sys


def run_cli(*args: str, timeout_s: float = 600.0, **kwargs) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "raptar_twin", *map(str, args)],
                          capture_output=True, text=True, timeout=timeout_s, **kwargs)


def small_scenario(name: str) -> str:
    """A four-point, 8 cm scenario (one ring at theta 20 deg) for CLI tests that need a real
    but short campaign."""
    return f"""
name = "{name}"
[grid]
[[grid.shells]]
radius_m = 0.08
dphi_deg = 90
theta_deg = [20]
[robot]
scaling = 0.5
[acquisition]
dwell_s = 0.05
"""
