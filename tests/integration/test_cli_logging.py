"""-v / --log-level / --log-file through the real command line.

The log file of a twin run holds the analyzer's SCPI exchange (each command as sent, each
answer, a long trace cut with its length) and the campaign's steps, while stdout and stderr
stay as they are without logging; a bad level or a log file in a missing directory is refused
in one line (exit 2) before anything is written.
"""

from __future__ import annotations

import json
import re

from raptar_twin.backends.pxa.driver import LOG_ANSWER_CHARS
from raptar_twin.scenario.loader import load_scenario

from ..cli_helpers import run_cli, small_scenario

SMALL = small_scenario("logging_small")
POINTS = 4
STAMP = r"\d{4}-\d\d-\d\dT\d\d:\d\d:\d\d\.\d{3}Z"


def test_the_log_file_of_a_twin_run_holds_the_scpi_exchange(tmp_path):
    scenario = tmp_path / "small.toml"
    scenario.write_text(SMALL)
    log_file = tmp_path / "lab-day.log"
    result = run_cli("run", scenario, "--out", tmp_path / "run", "--no-rrd", "--json",
                     "--log-file", log_file, "--log-level", "debug")
    assert result.returncode == 0, result.stderr[-2000:]
    assert json.loads(result.stdout.strip().splitlines()[-1])["measured"] == POINTS
    assert "DEBUG" not in result.stderr and "INFO" not in result.stderr  # stderr: warnings only
    lines = log_file.read_text(encoding="utf-8").splitlines()
    assert lines and all(re.match(STAMP + r" (DEBUG|INFO|WARNING) raptar_twin\.", line)
                         for line in lines)
    scpi = [line.split(" << ", 1)[1] for line in lines
            if " DEBUG raptar_twin.backends.pxa.driver: " in line and " << " in line]
    acq = load_scenario(scenario).acquisition
    # the configuration as sent, the identity and the settings read back, every acquisition
    assert "*CLS" in scpi and ":INIT:CONT 0" in scpi
    center = next(c for c in scpi if c.startswith(":SENS:FREQ:CENT "))
    assert float(center.split()[1]) == acq.center_freq_hz
    idn = next(c for c in scpi if c.startswith("*IDN? >> "))
    assert "Keysight Technologies,N9030B" in idn
    assert any(c.startswith(":SENS:FREQ:CENT? >> ") for c in scpi)
    assert sum(c == ":INIT:IMM" for c in scpi) == POINTS
    traces = [c for c in scpi if c.startswith(":TRAC:DATA? TRACE1 >> ")]
    assert len(traces) == POINTS
    for trace in traces:  # an ASCII trace of 1001 values is cut, and says how long it was
        shown = trace.split(" >> ", 1)[1]
        assert len(shown) < LOG_ANSWER_CHARS + 40
        assert re.search(r"\.\.\. \((\d+) characters\)$", shown)
    # the campaign's steps at INFO: each point started and measured, the session's end
    for index in range(POINTS):
        assert any(f"INFO raptar_twin.campaign.controller: point {index} (phi" in line
                   and "start" in line for line in lines)
        assert any(f"INFO raptar_twin.campaign.controller: point {index}: measured, " in line
                   for line in lines)
    assert any("session 0 ended: finished" in line for line in lines)
    assert lines[-1].endswith("exit code 0")


def test_default_and_verbose_logging_on_any_command(tmp_path):
    scenario = tmp_path / "small.toml"
    scenario.write_text(SMALL)
    quiet = run_cli("validate", scenario)
    assert quiet.returncode == 0 and quiet.stderr == ""
    for words in (("-v", "validate", scenario), ("validate", scenario, "-v"),
                  ("validate", scenario, "--log-level", "INFO")):
        loud = run_cli(*words)
        assert loud.returncode == 0, loud.stderr
        assert loud.stdout == quiet.stdout  # results are untouched
        assert re.search(STAMP + r" INFO raptar_twin.cli: raptar-twin .*validate", loud.stderr)


def test_a_bad_log_level_is_refused_in_one_line(tmp_path):
    scenario = tmp_path / "small.toml"
    scenario.write_text(SMALL)
    result = run_cli("run", scenario, "--out", tmp_path / "run", "--log-level", "LOUD")
    assert result.returncode == 2
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in result.stderr
    assert lines[0].startswith("error: <command line>: --log-level: unknown log level 'LOUD'")
    assert "DEBUG" in lines[0] and "WARNING" in lines[0]  # the valid choices
    assert not (tmp_path / "run").exists()


def test_a_log_file_in_a_missing_directory_is_refused_before_anything_is_written(tmp_path):
    scenario = tmp_path / "small.toml"
    scenario.write_text(SMALL)
    missing = tmp_path / "no-such-dir" / "run.log"
    result = run_cli("run", scenario, "--out", tmp_path / "run", "--log-file", missing)
    assert result.returncode == 2
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in result.stderr
    assert lines[0].startswith(f"error: <command line>: --log-file: {missing}: directory ")
    assert "does not exist" in lines[0]
    assert not missing.parent.exists() and not (tmp_path / "run").exists()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["small.toml"]
