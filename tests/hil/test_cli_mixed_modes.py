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
from raptar_twin.cell.scene import nominal_scene
from raptar_twin.rf import build_rf_model
from raptar_twin.arm import HOME_Q_RAD
from raptar_twin.scenario.loader import load_scenario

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
# Noise, drift, jitter and the MAX-HOLD statistic of the virtual PXA around the model's power.
PREDICTION_TOL_DB = 1.0
HIGH_SNR_DB = 20.0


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
    assert all(r.q_rad is not None for r in records)
    # The analyzer saw the real arm: each power is the twin's RF model at the probe pose that the
    # *measured* joints give through the nominal kinematics (independent FK and RF evaluation).
    loaded = load_scenario(scenario)
    scene = nominal_scene(loaded.rig)
    model = build_rf_model(loaded.rf, base_dir=loaded.base_dir)
    predicted = [model.received_power_dbm(scene.fk(r.q_rad)[1], scene.dut_pose(), None)
                 for r in records]
    # Co-polar azimuths (tone far above the held noise floor) read the model's power; on the
    # cross-polar ones the tone sinks into the MAX-HOLD noise, far below the co-polar readings.
    strong = [(r, p) for r, p in zip(records, predicted) if p - r.noise_floor_dbm > HIGH_SNR_DB]
    weak = [r for r, p in zip(records, predicted) if p - r.noise_floor_dbm <= HIGH_SNR_DB]
    assert len(strong) >= 2 and len({round(p, 1) for _, p in strong}) == len(strong)
    for r, p in strong:
        assert abs(r.power_dbm - p) < PREDICTION_TOL_DB, (r.index, r.power_dbm, p)
    assert max(p for _, p in strong) - min(p for _, p in strong) > 2 * PREDICTION_TOL_DB
    assert all(r.power_dbm < min(s.power_dbm for s, _ in strong) - HIGH_SNR_DB for r in weak)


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
