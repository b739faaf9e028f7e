"""Preflight against franky-sim + the virtual PXA, and against addresses where nothing listens."""

from __future__ import annotations

import random
import socket
import time

import numpy as np
import pytest

from raptar_twin.backends.campaign_backends import visa_tcp_endpoint
from raptar_twin.backends.clock import WallClock
from raptar_twin.backends.pxa.emulator import StaticPoseSource, VirtualPXA
from raptar_twin.backends.pxa.server import serve_analyzer
from raptar_twin.campaign.preflight import PreflightReport, run_preflight
from raptar_twin.errors import InstrumentError, RobotFault, ScenarioError
from raptar_twin.rf import build_rf_model
from raptar_twin.scenario.loader import load_scenario
from tests.hil.conftest import random_loopback_host

TIMEOUT_S = 2.0
# A small scan keeps "the whole scan planned in the twin" quick: 8 cm, theta 0/20, every 60 deg.
SCENARIO_TOML = """
name = "preflight_fr3"
description = "preflight test: 8 cm, 12 points, FR3"

[grid]
order = "serpentine"

[[grid.shells]]
radius_m = 0.08
dphi_deg = 60
theta_deg = [0, 20]

[robot]
profile = "{profile}"
scaling = 0.3
"""


def _scenario(tmp_path, profile: str = "fr3"):
    path = tmp_path / f"preflight_{profile}.toml"
    path.write_text(SCENARIO_TOML.format(profile=profile))
    return load_scenario(path)


@pytest.fixture
def virtual_pxa():
    static = StaticPoseSource(np.eye(4), np.eye(4))
    server = serve_analyzer(VirtualPXA(build_rf_model(), static, WallClock(),
                                       np.random.default_rng(0)))
    yield server.resource_string
    server.close()


def _closed_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]  # nothing listens once it is closed


def test_preflight_passes_on_franky_sim_and_the_virtual_pxa(tmp_path, franky_sim_factory,
                                                            virtual_pxa):
    scenario = _scenario(tmp_path)
    sim = franky_sim_factory(scenario.robot.home_q_rad)
    report = run_preflight(scenario, sim.url, virtual_pxa, timeout_s=TIMEOUT_S)
    assert isinstance(report, PreflightReport)
    names = [c.name for c in report.checks]
    assert names == ["robot link", "analyzer link", "analyzer identity", "analyzer settings",
                     "robot model", "robot state", "home reachable", "scan plan"]
    assert report.ok, "\n".join(report.lines())
    detail = {c.name: c.detail for c in report.checks}
    assert "N9030B" in detail["analyzer identity"]
    assert "fr3 arm" in detail["robot model"]
    assert report.plan["points"] == 12 and report.plan["coverage"] == 1.0
    assert report.plan["estimated_lab_s"] > 12 * scenario.acquisition.dwell_s
    assert report.to_json_dict()["ok"] is True
    assert report.lines()[-1].startswith("preflight passed")


def test_wrong_profile_fails_the_model_check(tmp_path, franky_sim_factory, virtual_pxa):
    scenario = _scenario(tmp_path, profile="panda")  # franky-sim is an FR3
    sim = franky_sim_factory(scenario.robot.home_q_rad)
    report = run_preflight(scenario, sim.url, virtual_pxa, timeout_s=TIMEOUT_S)
    assert not report.ok
    failed = {c.name: c.detail for c in report.failed}
    assert list(failed) == ["robot model"]
    assert "'fr3'" in failed["robot model"] and "'panda'" in failed["robot model"]


def test_robot_where_nothing_listens_fails_within_the_timeout(tmp_path, virtual_pxa):
    scenario = _scenario(tmp_path)
    host = random_loopback_host(random.Random(time.monotonic_ns()))
    t0 = time.monotonic()
    with pytest.raises(RobotFault) as info:
        run_preflight(scenario, f"franka://{host}", virtual_pxa, timeout_s=TIMEOUT_S)
    assert time.monotonic() - t0 < TIMEOUT_S
    assert host in str(info.value) and "\n" not in str(info.value)


def test_analyzer_on_a_closed_port_fails_within_the_timeout(tmp_path, franky_sim_factory):
    scenario = _scenario(tmp_path)
    sim = franky_sim_factory(scenario.robot.home_q_rad)
    resource = f"TCPIP0::127.0.0.1::{_closed_port()}::SOCKET"
    t0 = time.monotonic()
    with pytest.raises(InstrumentError) as info:
        run_preflight(scenario, sim.url, resource, timeout_s=TIMEOUT_S)
    assert time.monotonic() - t0 < TIMEOUT_S
    assert resource in str(info.value) and "\n" not in str(info.value)


def test_malformed_robot_url_is_bad_input(tmp_path):
    with pytest.raises(ScenarioError, match="robot: libfranka always connects to port"):
        run_preflight(_scenario(tmp_path), "franka://10.0.0.2:80", "twin", timeout_s=TIMEOUT_S)


@pytest.mark.parametrize("resource, endpoint", [
    ("TCPIP0::127.0.0.1::5025::SOCKET", ("127.0.0.1", 5025)),
    ("TCPIP::pxa.lab::INSTR", ("pxa.lab", 111)),
    ("TCPIP0::10.1.2.3::hislip0::INSTR", ("10.1.2.3", 4880)),
    ("TCPIP0::pxa.sim::5025::SOCKET@sim", None),
    ("USB0::0x2A8D::0x0B0B::MY1234::INSTR", None),
])
def test_visa_tcp_endpoints(resource, endpoint):
    assert visa_tcp_endpoint(resource) == endpoint
