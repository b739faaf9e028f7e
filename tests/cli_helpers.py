"""Run the real ``raptar-twin`` entry point in a subprocess."""

from __future__ import annotations

import subprocess
import sys


def run_cli(*args: str, timeout_s: float = 600.0, **kwargs) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "raptar_twin", *map(str, args)],
                          capture_output=True, text=True, timeout=timeout_s, **kwargs)


def small_scenario(name: str, *, dphi_deg: float = 90, tail: str = "") -> str:
    """A short 8 cm scenario (one ring at theta 20 deg, four points at the default step) for CLI
    tests that need a real but short campaign. ``tail`` follows the ``[acquisition]`` table's
    ``dwell_s`` line, so it may add acquisition keys before tables of its own."""
    return f"""
name = "{name}"
[grid]
[[grid.shells]]
radius_m = 0.08
dphi_deg = {dphi_deg:g}
theta_deg = [20]
[robot]
scaling = 0.5
[acquisition]
dwell_s = 0.05
""" + tail
