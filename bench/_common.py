"""Shared bench helpers: where results go and how they are written."""

from __future__ import annotations

import json
import platform
import sys
from pathlib import Path

REPO_ROOT = Path(__file__).resolve().parents[1]
RESULTS = REPO_ROOT / "bench" / "results"
SCENARIOS = REPO_ROOT / "scenarios"
TABLE_IV = ("table4_4cm_15deg", "table4_5cm_10deg", "table4_8cm_20deg", "table4_15cm_15deg")


def write_result(name: str, result: dict) -> Path:
    RESULTS.mkdir(parents=True, exist_ok=True)
    result = {"machine": {"python": sys.version.split()[0], "platform": platform.platform(),
                          "processor": platform.processor()}, **result}
    path = RESULTS / f"{name}.json"
    path.write_text(json.dumps(result, indent=2))
    print(json.dumps(result, indent=2))
    print(f"wrote {path}")
    return path
