"""Import rules: rf/ is numpy/scipy only; only backends/pxa.py imports pyvisa."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import raptar_twin

PACKAGE = Path(raptar_twin.__file__).parent
PYVISA_FREE = ["raptar_twin.rf", "raptar_twin.rf.pattern_io", "raptar_twin.rf.reference", "raptar_twin.rf.validity",
               "raptar_twin.backends.protocols", "raptar_twin.backends.analyzer_types",
               "raptar_twin.backends.pxa_emulator", "raptar_twin.clock"]


def test_rf_and_emulator_import_neither_pyvisa_nor_mujoco():
    code = ("import sys; " + "; ".join(f"import {m}" for m in PYVISA_FREE) +
            "; bad = [m for m in ('pyvisa', 'mujoco', 'ompl', 'franky') if m in sys.modules]; print(','.join(bad))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.strip() == ""


def test_only_pxa_py_imports_pyvisa_among_my_modules():
    mine = list((PACKAGE / "rf").glob("*.py")) + [PACKAGE / "clock.py"] + \
        [PACKAGE / "backends" / n for n in ("protocols.py", "analyzer_types.py", "pxa_emulator.py", "pxa.py")]
    importers = {p.name for p in mine if "import pyvisa" in p.read_text() or "from pyvisa" in p.read_text()}
    assert importers == {"pxa.py"}
