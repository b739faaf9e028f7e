"""The lab-day checks, in the order the checklist in docs/lab-day.md runs them: the instrument's identity,
preflight of both sides, then a 4-point scan with the real arm and the real analyzer.

Skipped unless ``RAPTAR_HARDWARE=1`` (see conftest.py). The scan moves the arm: clear the cell.
"""

from __future__ import annotations

import pytest

from raptar_twin.backends.campaign_backends import CONNECT_TIMEOUT_S, build_bench, connect_analyzer
from raptar_twin.campaign.preflight import run_preflight
from raptar_twin.campaign.run import run_campaign
from raptar_twin.scenario.spec import parse_scenario

pytestmark = pytest.mark.hardware

SUPPORTED_MODELS = ("N9030A", "N9030B", "N9040B")
FOUR_POINTS = """
name = "lab_four_points"
description = "Lab-day smoke scan: 4 points on the 8 cm shell at theta 20 deg"
[grid]
[[grid.shells]]
radius_m = 0.08
dphi_deg = 90
theta_deg = [20]
[acquisition]
dwell_s = 2.0
"""


def test_analyzer_identity(analyzer_resource):
    analyzer = connect_analyzer(analyzer_resource, CONNECT_TIMEOUT_S)
    try:
        idn = analyzer.identify()
    finally:
        analyzer.close()
    assert idn.startswith("Keysight") or idn.startswith("Agilent"), idn
    assert any(model in idn for model in SUPPORTED_MODELS), idn


def test_preflight_passes(lab_scenario, robot_url, analyzer_resource):
    report = run_preflight(lab_scenario, robot_url, analyzer_resource,
                           timeout_s=CONNECT_TIMEOUT_S)
    assert report.ok, "\n".join(report.lines())


def test_four_point_scan_with_the_real_arm_and_analyzer(robot_url, analyzer_resource,
                                                        tmp_path):
    scenario = parse_scenario(FOUR_POINTS, str(tmp_path / "four_points.toml"))
    with build_bench(scenario, robot=robot_url, analyzer=analyzer_resource) as bench:
        run = run_campaign(scenario, bench, out=tmp_path / "run")
    assert run.completeness.complete, run.completeness.summary()
    assert all(r.valid and r.q_rad is not None for r in run.records)
