"""Synthetic RF model: antenna patterns, link budget, multipath, noise, free-space reference.

numpy/scipy only (no MuJoCo, no pyvisa): the twin feeds it true poses, the virtual PXA turns its
power into a trace. Names are re-exported lazily so that reading a scenario (which needs only
``rf.config``) does not pull in scipy.
"""

from __future__ import annotations

import importlib
from typing import Any

_EXPORTS = {
    "RfConfig": "config", "rf_config_from_mapping": "config",
    "LinkBudget": "link_budget", "PathContribution": "link_budget", "RfModel": "link_budget",
    "TABLE_TOP_Z_M": "multipath", "PlaneReflector": "multipath", "rig_reflectors": "multipath",
    "AntennaPattern": "patterns", "DutPattern": "patterns", "HornPattern": "patterns",
    "TablePattern": "patterns", "build_rf_model": "model",
}
__all__ = sorted(_EXPORTS)


def __getattr__(name: str) -> Any:
    if name not in _EXPORTS:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    return getattr(importlib.import_module(f"{__name__}.{_EXPORTS[name]}"), name)
