"""Lab-day tests: they talk to the real Franka and the real PXA, so they run only when asked.

    RAPTAR_HARDWARE=1 RAPTAR_ROBOT=franka://172.16.0.2 RAPTAR_ANALYZER=TCPIP0::pxa::5025::SOCKET \\
        python -m pytest -m hardware tests/hardware

``RAPTAR_ROBOT`` / ``RAPTAR_ANALYZER`` may be left out to test only the other side; without
``RAPTAR_HARDWARE=1`` every test here is skipped (CI, a developer's laptop).
"""

from __future__ import annotations

import os

import pytest

from raptar_twin.scenario.loader import load_scenario


def pytest_collection_modifyitems(config, items):
    if os.environ.get("RAPTAR_HARDWARE") == "1":
        return
    skip = pytest.mark.skip(reason="lab hardware: set RAPTAR_HARDWARE=1 and the addresses")
    for item in items:
        if "hardware" in item.keywords:
            item.add_marker(skip)


def _address(name: str) -> str:
    value = os.environ.get(name)
    if not value:
        pytest.skip(f"{name} is not set")
    return value


@pytest.fixture
def robot_url() -> str:
    return _address("RAPTAR_ROBOT")


@pytest.fixture
def analyzer_resource() -> str:
    return _address("RAPTAR_ANALYZER")


@pytest.fixture
def lab_scenario():
    """The scenario of the day (``RAPTAR_SCENARIO``, default the 8 cm Table IV scan)."""
    return load_scenario(os.environ.get("RAPTAR_SCENARIO", "table4_8cm_20deg"))
