"""meta.json as the record of how a run was made, through real runs.

A run started through the API on the twin's in-process virtual PXA and stopped half-way, then
resumed from the command line against another analyzer (a virtual PXA served on its own TCP
port, as `serve-analyzer` does): meta.json lists both sessions, each with its own backends,
the identity and read-back settings of its own analyzer, its invocation and its exit; a refused
resume in between leaves meta.json byte for byte as it was. A run killed mid-way is reported
``killed`` by ``status``.
"""

from __future__ import annotations

import json
import signal
import subprocess
import sys
import threading
import time
from datetime import datetime

import numpy as np

import raptar_twin as rt
from raptar_twin.backends.clock import SimClock
from raptar_twin.backends.protocols import ScanObserverBase
from raptar_twin.backends.pxa.emulator import StaticPoseSource, VirtualPXA
from raptar_twin.backends.pxa.server import serve_analyzer
from raptar_twin.campaign.journal import JOURNAL_NAME, META_NAME, read_journal
from raptar_twin.geometry import make_transform, probe_pose
from raptar_twin.rf import build_rf_model

from ..cli_helpers import run_cli, small_scenario
from ..conftest import scenario_path

SMALL = small_scenario("provenance_small")
STOP_AFTER = 2


class _StopAfter(ScanObserverBase):
    def __init__(self, n: int, stop: threading.Event) -> None:
        self.n, self.stop, self.seen = n, stop, 0

    def on_point(self, record, motion) -> None:
        self.seen += record.status != "fault"
        if self.seen >= self.n:
            self.stop.set()


def _other_analyzer():
    T_dut = make_transform(None, [0.44, 0.17, 0.1225])
    emulator = VirtualPXA(build_rf_model(), StaticPoseSource(probe_pose(T_dut, 0.0, 0.0, 0.08),
                                                             T_dut),
                          SimClock(), np.random.default_rng(0))
    return serve_analyzer(emulator)


def _utc(text: str) -> datetime:
    return datetime.fromisoformat(text)


def test_a_run_resumed_against_another_analyzer_lists_both_sessions(tmp_path):
    scenario_file = tmp_path / "small.toml"
    scenario_file.write_text(SMALL)
    scenario = rt.load_scenario(scenario_file)
    run_dir = tmp_path / "run"
    stop = threading.Event()
    try:
        rt.run_campaign(scenario, out=run_dir, rrd=False, progress=False, stop=stop,
                        observers=[_StopAfter(STOP_AFTER, stop)])
        raise AssertionError("the run should have stopped")
    except rt.ScanStopped:
        pass
    meta = json.loads((run_dir / META_NAME).read_text())
    assert [s["kind"] for s in meta["sessions"]] == ["start"]
    assert meta["exit"]["status"] == "stopped" and meta["sessions"][0]["exit"] == meta["exit"]

    # A refused resume (another scenario) leaves meta.json and the journal as they were.
    before = {name: (run_dir / name).read_bytes() for name in (META_NAME, JOURNAL_NAME)}
    other = tmp_path / "other.toml"
    other.write_text(SMALL.replace("dwell_s = 0.05", "dwell_s = 0.06"))
    refused = run_cli("run", other, "--resume", run_dir, "--no-rrd")
    assert refused.returncode == 2 and len(refused.stderr.strip().splitlines()) == 1
    assert {name: (run_dir / name).read_bytes() for name in before} == before

    server = _other_analyzer()
    try:
        resumed = run_cli("run", scenario_file, "--resume", run_dir, "--analyzer",
                          server.resource_string, "--no-rrd", "--json", timeout_s=300)
    finally:
        server.close()
    assert resumed.returncode == 0, resumed.stderr[-2000:]
    meta = json.loads((run_dir / META_NAME).read_text())
    start, resumption = meta["sessions"]
    assert (start["kind"], resumption["kind"]) == ("start", "resume")
    assert (start["points_done_before"], resumption["points_done_before"]) == (0, STOP_AFTER)

    # Each session is credited with its own analyzer, and each analyzer's answers.
    assert start["backends"]["analyzer"] == "virtual PXA over TCP"
    assert start["backends"]["clock"] == "SimClock"
    assert resumption["backends"]["analyzer"] == server.resource_string
    assert resumption["backends"]["analyzer_resource"] == server.resource_string
    assert start["backends"]["analyzer_resource"] != server.resource_string
    assert resumption["backends"]["clock"] == "WallClock"
    assert meta["backends"] == start["backends"]  # the top level stays the start's
    acq = scenario.acquisition
    for session in (start, resumption):
        analyzer = session["analyzer"]
        assert analyzer["idn"].startswith("Keysight Technologies,N9030B,")
        settings = analyzer["settings"]
        assert settings["center_hz"] == acq.center_freq_hz
        assert (settings["span_hz"], settings["rbw_hz"]) == (acq.span_hz, acq.rbw_hz)
        assert (settings["sweep_points"], settings["trace_type"]) == (acq.sweep_points, "MAXH")
        assert session["project"]["version"] == rt.__version__
        assert session["versions"]["numpy"] == np.__version__

    # What started each session, and how each one ended.
    assert start["invocation"]["api"] == "raptar_twin.run_campaign"
    assert start["invocation"]["arguments"]["out"] == str(run_dir)
    line = resumption["invocation"]["command_line"]
    assert line[:3] == ["raptar-twin", "run", str(scenario_file)]
    assert line[line.index("--analyzer") + 1] == server.resource_string
    assert start["exit"]["status"] == "stopped" and start["exit"]["exit_code"] is None
    assert "before point" in start["exit"]["message"]
    assert resumption["exit"] == {"status": "finished", "exit_code": 0}
    assert meta["exit"] == resumption["exit"] and meta["ended_utc"] == resumption["ended_utc"]
    assert meta["started_utc"] == start["started_utc"]
    assert (_utc(start["started_utc"]) <= _utc(start["ended_utc"])
            <= _utc(resumption["started_utc"]) <= _utc(resumption["ended_utc"]))

    # The dataset carries the same record; status reads the exit.
    records = read_journal(run_dir / JOURNAL_NAME).records
    assert sorted(r.index for r in records if r.status != "fault") == [0, 1, 2, 3]
    ds = rt.open_run(run_dir).dataset
    assert json.loads(ds.attrs["sessions"]) == meta["sessions"]
    assert json.loads(ds.attrs["exit"]) == meta["exit"]
    status = rt.run_status(run_dir)
    assert (status.sessions, status.exit_status, status.exit_code) == (2, "finished", 0)


def test_a_killed_run_is_reported_killed_by_status(tmp_path):
    run_dir = tmp_path / "run"
    proc = subprocess.Popen([sys.executable, "-m", "raptar_twin", "run",
                             str(scenario_path("table4_8cm_20deg")), "--out", str(run_dir),
                             "--no-rrd"], stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    journal = run_dir / JOURNAL_NAME
    deadline = time.monotonic() + 120.0
    while time.monotonic() < deadline and proc.poll() is None:
        if journal.exists() and journal.read_bytes().count(b"\n") >= 2:
            break
        time.sleep(0.01)
    proc.send_signal(signal.SIGKILL)
    proc.communicate(timeout=60)
    assert proc.returncode == -signal.SIGKILL
    meta = json.loads((run_dir / META_NAME).read_text())
    assert meta["sessions"][-1]["exit"] == {"status": "running"}  # it never recorded an end
    assert meta["ended_utc"] is None
    shown = run_cli("status", run_dir, "--json")
    assert shown.returncode == 0, shown.stderr
    status = json.loads(shown.stdout.strip().splitlines()[-1])
    assert status["exit_status"] == "killed" and status["running"] is False
    assert status["sessions"] == 1 and status["exit_code"] is None
    text = run_cli("status", run_dir)
    assert "killed or crashed" in text.stdout
