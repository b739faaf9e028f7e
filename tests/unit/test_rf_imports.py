"""rf/, the SCPI types, the emulator and the clock load without pyvisa, MuJoCo, OMPL or franky
(the virtual PXA must run where only numpy is installed)."""

from __future__ import annotations

import subprocess
import sys

PYVISA_FREE = ["raptar_twin.rf", "raptar_twin.rf.pattern_io", "raptar_twin.rf.reference", "raptar_twin.rf.validity",
               "raptar_twin.backends.protocols", "raptar_twin.backends.pxa.scpi",
               "raptar_twin.backends.pxa.emulator", "raptar_twin.backends.clock"]


def test_rf_and_emulator_import_neither_pyvisa_nor_mujoco():
    code = ("import sys; " + "; ".join(f"import {m}" for m in PYVISA_FREE) +
            "; bad = [m for m in ('pyvisa', 'mujoco', 'ompl', 'franky') if m in sys.modules]; print(','.join(bad))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.strip() == ""
