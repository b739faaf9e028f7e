"""Power validity and instrument faults through the real controller and CLI.

An out-of-range power is journaled ``invalid`` with the bound it broke (decided independently
here from the scenario's bounds); a garbled trace stops the run with exit 3 and one line naming
the resume command, and the journal then resumes to every point exactly once.
"""

from __future__ import annotations

import json
import subprocess
import sys
import time

import numpy as np

from raptar_twin.backends.clock import SimClock
from raptar_twin.backends.pxa.emulator import StaticPoseSource, VirtualPXA
from raptar_twin.backends.pxa.server import serve_analyzer
from raptar_twin.campaign.journal import JOURNAL_NAME, read_journal
from raptar_twin.geometry import make_transform, probe_pose
from raptar_twin.rf import build_rf_model
from raptar_twin.scenario.faults_spec import RecoverySpec

from ..cli_helpers import run_cli, small_scenario
from ..conftest import scenario_path

# The 8 cm scan's powers span about -29 .. -60 dBm: an upper bound of -35 dBm makes the strong
# points out of range and leaves the weak ones valid.
UPPER_DBM = -35.0
LOWER_DBM = -80.0
FAULT_AFTER_POINTS = 2
SMALL = small_scenario("fault_small")


def test_out_of_range_powers_are_journaled_invalid_with_the_bound(tmp_path):
    text = scenario_path("table4_8cm_20deg").read_text()
    text = text.replace("[rig]", f"[acquisition]\npower_min_dbm = {LOWER_DBM}\n"
                                 f"power_max_dbm = {UPPER_DBM}\n\n[rig]")
    scenario = tmp_path / "bounded.toml"
    scenario.write_text(text)
    result = run_cli("run", scenario, "--out", tmp_path / "run", "--no-rrd", "--json")
    assert result.returncode == 0, result.stderr[-2000:]
    records = read_journal(tmp_path / "run" / JOURNAL_NAME).records
    acquired = [r for r in records if r.status in ("measured", "invalid")]
    assert len(acquired) == 72
    above = [r for r in acquired if r.power_dbm > UPPER_DBM]
    inside = [r for r in acquired if LOWER_DBM <= r.power_dbm <= UPPER_DBM]
    assert above and inside and len(above) + len(inside) == 72
    assert all(r.status == "invalid" and not r.valid and "upper bound" in r.reason for r in above)
    assert all(r.status == "measured" and r.valid for r in inside)
    summary = json.loads(result.stdout.strip().splitlines()[-1])
    assert summary["measured"] == len(inside) and summary["coverage"] < 1.0


def _analyzer():
    T_dut = make_transform(None, [0.44, 0.17, 0.1225])
    emulator = VirtualPXA(build_rf_model(), StaticPoseSource(probe_pose(T_dut, 0.0, 0.0, 0.08),
                                                             T_dut),
                          SimClock(), np.random.default_rng(0))
    return emulator, serve_analyzer(emulator)


def test_garbled_trace_exits_3_with_the_journal_intact_then_resumes(tmp_path):
    scenario = tmp_path / "small.toml"
    scenario.write_text(SMALL)
    run_dir = tmp_path / "run"
    emulator, server = _analyzer()
    try:
        proc = subprocess.Popen([sys.executable, "-m", "raptar_twin", "run", str(scenario),
                                 "--analyzer", server.resource_string, "--out", str(run_dir),
                                 "--no-rrd"], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                                text=True)
        journal = run_dir / JOURNAL_NAME
        deadline = time.monotonic() + 120.0
        while time.monotonic() < deadline and proc.poll() is None:
            if journal.exists() and journal.read_bytes().count(b"\n") >= FAULT_AFTER_POINTS:
                emulator.inject_trace_fault("garbage")
                break
            time.sleep(0.01)
        _, stderr = proc.communicate(timeout=120)
        assert proc.returncode == 3, stderr
        lines = stderr.strip().splitlines()
        assert len(lines) == 1 and "InstrumentError" in lines[0] and "Traceback" not in stderr
        assert f"--resume {run_dir}" in lines[0]
        before = read_journal(journal).records
        measured = [r for r in before if r.status != "fault"]
        assert FAULT_AFTER_POINTS <= len(measured) < 4 and all(r.valid for r in measured)
        # a trace that stays garbled: tried [recovery] point_attempts times, each one journaled
        faults = before[len(measured):]
        attempts = RecoverySpec().point_attempts
        assert len(faults) == attempts and len({r.index for r in faults}) == 1
        assert all("malformed" in r.reason for r in faults)

        emulator.inject_trace_fault(None)
        resumed = run_cli("run", scenario, "--analyzer", server.resource_string, "--resume",
                          run_dir, "--no-rrd", "--json", timeout_s=300)
        assert resumed.returncode == 0, resumed.stderr[-2000:]
    finally:
        server.close()
    records = read_journal(journal).records
    measured_once = sorted(r.index for r in records if r.status != "fault")
    assert measured_once == [0, 1, 2, 3]  # every point exactly once (besides its faults)
    assert records[:len(before)] == before  # the journal was appended to, never rewritten
    assert json.loads(resumed.stdout.strip().splitlines()[-1])["measured"] == 4
