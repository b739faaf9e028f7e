"""Operating a long scan: `status` read from another process while the run goes on, a station
file for the lab PC, and a viewer served over the network for a PC without a display."""

from __future__ import annotations

import json
import os
import socket
import subprocess
import sys
import time
import urllib.request

import pytest

from raptar_twin.campaign.journal import JOURNAL_NAME
from raptar_twin.campaign.station import STATION_ENV

from ..cli_helpers import run_cli

pytestmark = pytest.mark.slow  # whole campaigns

SCENARIO = "table4_8cm_20deg"
POINTS = 72
# The run status watches: long enough that a `status` process started under load still finds it
# scanning (the twin runs 72 points in a few seconds).
WATCHED, WATCHED_POINTS = "table4_5cm_10deg", 252
POLL_S = 0.05


def _start_run(run_dir, *extra: str, scenario: str = SCENARIO) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-m", "raptar_twin", "run", scenario, "--out",
                             str(run_dir), *extra], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)


def test_status_follows_a_run_from_another_process(tmp_path):
    run_dir = tmp_path / "run"
    proc = _start_run(run_dir, "--no-rrd", scenario=WATCHED)
    seen = None
    deadline = time.monotonic() + 120.0
    while proc.poll() is None and time.monotonic() < deadline:
        journal = run_dir / JOURNAL_NAME
        if journal.exists() and journal.read_bytes().count(b"\n") >= 5:
            result = run_cli("status", run_dir, "--json")
            assert result.returncode == 0, result.stderr
            seen = json.loads(result.stdout.strip().splitlines()[-1])
            if seen["running"]:
                break
        time.sleep(POLL_S)
    assert seen is not None and seen["running"], seen
    assert 5 <= seen["settled"] < WATCHED_POINTS and seen["points"] == WATCHED_POINTS
    assert seen["lab_left_s"] > 0 and seen["last"]["status"] == "measured"
    proc.communicate(timeout=120)
    assert proc.returncode == 0
    done = run_cli("status", run_dir)
    assert done.returncode == 0
    assert "finished" in done.stdout
    assert f"{WATCHED_POINTS} of {WATCHED_POINTS} settled" in done.stdout
    assert "faults   0" in done.stdout


def test_status_of_something_that_is_not_a_run_is_one_line(tmp_path):
    result = run_cli("status", tmp_path)
    assert result.returncode == 2
    assert result.stderr.count("\n") == 1 and "meta.json" in result.stderr


def test_a_station_file_supplies_the_runs_root_and_flags_override_it(tmp_path):
    station = tmp_path / "station.toml"
    root = tmp_path / "lab-runs"
    station.write_text(f'robot = "twin"\nanalyzer = "twin"\nruns_root = "{root}"\n')
    env = {**os.environ, STATION_ENV: str(station)}
    shown = run_cli("station", "--json", env=env)
    assert shown.returncode == 0, shown.stderr
    effective = json.loads(shown.stdout.strip().splitlines()[-1])
    assert effective["runs_root"] == str(root) and effective["sources"]["runs_root"] == str(station)
    overridden = run_cli("station", "--json", env={**env, STATION_ENV: str(station)})
    assert json.loads(overridden.stdout.strip().splitlines()[-1])["robot"] == "twin"
    result = run_cli("run", SCENARIO, "--no-rrd", env=env)
    assert result.returncode == 0, result.stderr
    (made,) = root.iterdir()
    assert made.name.startswith(SCENARIO) and (made / JOURNAL_NAME).is_file()


@pytest.mark.parametrize("text,field", [
    ('robot = "ur5://arm"\n', "robot: unknown robot backend"),
    ('robots = "twin"\n', "robots: unknown field"),
    ('robot = \n', "station.toml: not a valid TOML station file"),
])
def test_a_bad_station_file_is_one_line_and_runs_nothing(tmp_path, text, field):
    station = tmp_path / "station.toml"
    station.write_text(text)
    result = run_cli("run", SCENARIO, "--station", station, "--out", tmp_path / "run")
    assert result.returncode == 2, result.stderr
    assert result.stderr.count("\n") == 1 and field in result.stderr
    assert not (tmp_path / "run").exists()


def _port_of(url: str) -> int:
    return int(url.split("://", 1)[1].split("/", 1)[0].rsplit(":", 1)[1])


def test_serve_viewer_prints_urls_a_browser_and_rerun_can_reach(tmp_path):
    run_dir = tmp_path / "run"
    proc = _start_run(run_dir, "--serve-viewer")
    line = proc.stderr.readline()
    try:
        assert line.startswith("viewer: open http://"), line
        web_url = line.split("open ", 1)[1].split(" ", 1)[0]
        grpc_url = line.split("rerun --connect ", 1)[1].rstrip("`\n")
        with urllib.request.urlopen(f"http://127.0.0.1:{_port_of(web_url)}/", timeout=10) as r:
            assert r.status == 200 and b"<html" in r.read().lower()
        with socket.create_connection(("127.0.0.1", _port_of(grpc_url)), timeout=5):
            pass
    finally:
        proc.communicate(timeout=120)
    assert proc.returncode == 0
    assert (run_dir / "run.rrd").is_file()
