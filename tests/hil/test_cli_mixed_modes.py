"""Mixed hardware-in-the-loop modes through the real CLI and preflight's exit
codes: the arm on franky-sim with the virtual analyzer, and the twin arm with an external VISA
instrument (a virtual PXA served by ``raptar-twin serve-analyzer`` in another process)."""

from __future__ import annotations

import json
import subprocess
import sys
import time

import numpy as np

from raptar_twin.campaign.journal import JOURNAL_NAME, read_journal
from raptar_twin.scenario.spec import HOME_Q_RAD

from ..cli_helpers import run_cli

SMALL_FR3 = """
name = "hil_small"
[grid]
[[grid.shells]]
radius_m = 0.08
dphi_deg = 90
theta_deg = [20]
[robot]
profile = "fr3"
scaling = 0.3
[acquisition]
dwell_s = 0.05
"""
CONNECT_TIMEOUT_S = 2.0


def _json(stdout: str) -> dict:
    return json.loads(stdout.strip().splitlines()[-1])


def test_motion_rehearsal_real_arm_with_virtual_analyzer(tmp_path, franky_sim_factory):
    server = franky_sim_factory(np.array(HOME_Q_RAD))
    scenario = tmp_path / "small.toml"
    scenario.write_text(SMALL_FR3)
    result = run_cli("run", scenario, "--robot", server.url, "--analyzer", "twin",
                     "--out", tmp_path / "run", "--no-rrd", "--json", timeout_s=300)
    assert result.returncode == 0, result.stderr[-2000:]
    summary = _json(result.stdout)
    assert summary["measured"] == 4 and summary["coverage"] == 1.0
    meta = json.loads((tmp_path / "run" / "meta.json").read_text())
    assert meta["backends"]["robot"].startswith("Franka via franky")
    assert meta["backends"]["clock"] == "WallClock"
    records = read_journal(tmp_path / "run" / JOURNAL_NAME).records
    # The analyzer saw the real arm: powers follow the probe around the ring, not a fixed pose.
    assert len({round(r.power_dbm, 3) for r in records}) == 4
    assert all(r.q_rad is not None for r in records)


def test_instrument_chain_with_no_robot_against_an_external_visa_resource(tmp_path):
    proc = subprocess.Popen([sys.executable, "-m", "raptar_twin", "serve-analyzer"],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        resource = proc.stdout.readline().strip()
        assert resource.startswith("TCPIP0::127.0.0.1::") and resource.endswith("::SOCKET")
        scenario = tmp_path / "small.toml"
        scenario.write_text(SMALL_FR3.replace('profile = "fr3"', 'profile = "panda"'))
        result = run_cli("run", scenario, "--robot", "twin", "--analyzer", resource,
                         "--out", tmp_path / "run", "--no-rrd", "--json", timeout_s=300)
        assert result.returncode == 0, result.stderr[-2000:]
        summary = _json(result.stdout)
        assert summary["measured"] == 4
        meta = json.loads((tmp_path / "run" / "meta.json").read_text())
        assert meta["backends"]["analyzer_resource"] == resource
        assert meta["backends"]["clock"] == "WallClock"
    finally:
        proc.terminate()
        proc.wait(timeout=10)


def test_preflight_against_nothing_listening_exits_3_in_one_line_within_timeout(tmp_path):
    scenario = tmp_path / "small.toml"
    scenario.write_text(SMALL_FR3)
    t0 = time.monotonic()
    result = run_cli("preflight", scenario, "--robot", "franka://127.0.0.1", "--analyzer",
                     "twin", "--timeout", str(CONNECT_TIMEOUT_S))
    elapsed = time.monotonic() - t0
    assert result.returncode == 3
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and "127.0.0.1" in lines[0] and "Traceback" not in result.stderr
    assert elapsed < CONNECT_TIMEOUT_S + 15.0  # interpreter start-up included


def test_preflight_against_franky_sim_and_virtual_pxa_passes(tmp_path, franky_sim_factory):
    server = franky_sim_factory(np.array(HOME_Q_RAD))
    scenario = tmp_path / "small.toml"
    scenario.write_text(SMALL_FR3)
    result = run_cli("preflight", scenario, "--robot", server.url, "--analyzer", "twin",
                     "--json", timeout_s=300)
    assert result.returncode == 0, result.stdout + result.stderr
    report = _json(result.stdout)
    assert report["ok"] is True
