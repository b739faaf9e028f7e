"""Shared bench helpers: where results go, how they are written, and under which machine load.

Every result file records the 1/5/15-minute load averages when the bench started (this module's
import) and when it wrote its result, plus the CPU count: on a shared machine a number means
little without the load it was measured under.
"""

from __future__ import annotations

import json
import os
import platform
import sys
from pathlib import Path

import numpy as np

REPO_ROOT = Path(__file__).resolve().parents[1]
RESULTS = REPO_ROOT / "bench" / "results"
SCENARIOS = REPO_ROOT / "scenarios"
TABLE_IV = ("table4_4cm_15deg", "table4_5cm_10deg", "table4_8cm_20deg", "table4_15cm_15deg")

LOAD_BEFORE = os.getloadavg()  # bench start: every bench imports this module first


def machine() -> dict:
    return {"python": sys.version.split()[0], "platform": platform.platform(),
            "processor": platform.processor(), "cpu_count": os.cpu_count(),
            "load_avg_1_5_15_before": [round(x, 2) for x in LOAD_BEFORE],
            "load_avg_1_5_15_after": [round(x, 2) for x in os.getloadavg()]}


def stat(values, percentile: float) -> float | None:
    """Percentile of a list, None when empty (e.g. every point unreachable)."""
    return float(np.percentile(values, percentile)) if len(values) else None


def write_result(name: str, result: dict) -> Path:
    RESULTS.mkdir(parents=True, exist_ok=True)
    result = {"machine": machine(), **result}
    path = RESULTS / f"{name}.json"
    path.write_text(json.dumps(result, indent=2))
    print(json.dumps(result, indent=2))
    print(f"wrote {path}")
    return path


DENSE_STEP_DEG = 0.25


def dense_path_free(checker, waypoints) -> bool:
    """Independent re-check of a planned path: every straight edge sampled at <= 0.25 deg of the
    largest joint move, each state through ``checker.check`` (its own threshold)."""
    w = np.asarray(waypoints, dtype=float)
    step = np.radians(DENSE_STEP_DEG)
    for a, b in zip(w[:-1], w[1:]):
        n = max(1, int(np.ceil(np.max(np.abs(b - a)) / step)))
        for s in np.linspace(0.0, 1.0, n + 1):
            if not checker.check(a + s * (b - a)).free:
                return False
    return True
