"""Shared test fixtures: repository paths and the shipped scenarios."""

from __future__ import annotations

from pathlib import Path

import pytest

REPO_ROOT = Path(__file__).resolve().parents[1]
SCENARIO_DIR = REPO_ROOT / "scenarios"
SHARED_DIR = REPO_ROOT.parent / "shared"
TABLE_IV = {
    "table4_4cm_15deg": 120,
    "table4_5cm_10deg": 252,
    "table4_8cm_20deg": 72,
    "table4_15cm_15deg": 120,
}


def scenario_path(name: str) -> Path:
    return SCENARIO_DIR / f"{name}.toml"


def shipped_scenarios() -> list[Path]:
    return sorted(SCENARIO_DIR.glob("*.toml"))


@pytest.fixture(scope="session")
def panda_reference_xml() -> Path:
    path = SHARED_DIR / "panda_reference" / "panda.xml"
    if not path.exists():
        pytest.skip("../shared/panda_reference is absent")
    return path
