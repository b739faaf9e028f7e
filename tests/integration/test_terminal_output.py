"""What a user at a terminal reads: ``-v`` log lines above the progress bar, never inside it;
a line while the report is written and the report's path at the end; ``plan`` formatted as
``run`` is (``--json`` at full precision); ``--version`` with the commit."""

from __future__ import annotations

import errno
import fcntl
import json
import os
import pty
import re
import shutil
import struct
import subprocess
import sys
import termios

import pytest

import raptar_twin
from raptar_twin.run_layout import RunLayout

from ..cli_helpers import run_cli, small_scenario

TIMESTAMP = re.compile(r"^\d{4}-\d\d-\d\dT\d\d:\d\d:\d\d\.\d{3}Z (INFO|DEBUG|WARNING) ")


def _in_a_terminal(*args: str, cwd) -> str:
    """The CLI with stdout and stderr on a pseudo-terminal of 120 columns (the bar shows, as
    for a user); everything it wrote, as the terminal received it."""
    master, slave = pty.openpty()
    fcntl.ioctl(slave, termios.TIOCSWINSZ, struct.pack("HHHH", 40, 120, 0, 0))
    proc = subprocess.Popen([sys.executable, "-m", "raptar_twin", *args], cwd=cwd,
                            stdin=subprocess.DEVNULL, stdout=slave, stderr=slave)
    os.close(slave)
    chunks = []
    while True:
        try:
            chunk = os.read(master, 65536)
        except OSError as exc:  # EIO: the other side is closed
            if exc.errno != errno.EIO:
                raise
            break
        if not chunk:
            break
        chunks.append(chunk)
    os.close(master)
    assert proc.wait(timeout=300) == 0
    return b"".join(chunks).decode("utf-8", "replace")


@pytest.mark.slow
def test_verbose_log_lines_sit_above_the_bar_and_the_end_says_what_is_written(tmp_path):
    (tmp_path / "small.toml").write_text(small_scenario("small"))
    text = _in_a_terminal("run", "small.toml", "--out", "run", "--no-rrd", "-v", cwd=tmp_path)
    lines = text.split("\r\n")
    assert any("scan:" in line and "4/4" in line for line in lines), text[-2000:]
    logged = [line for line in lines if " INFO raptar_twin." in line]
    assert sum("point 3: measured" in line for line in logged) == 1, text[-2000:]
    for line in logged:
        # What the terminal shows of the line: the text after its last carriage return. A
        # log line written into the bar would show the bar's text in front of it.
        shown = line.rsplit("\r", 1)[-1]
        assert TIMESTAMP.match(shown), repr(line)
    writing = next(i for i, line in enumerate(lines) if "scan done; writing run.nc" in line)
    last_bar = max(i for i, line in enumerate(lines) if "scan:" in line)
    assert writing > last_bar and lines[writing].rsplit("\r", 1)[-1] == \
        "run: scan done; writing run.nc, metrics.json and the report"
    results = [line for line in lines if line and not TIMESTAMP.match(line)]
    assert results[-1] == f"report: {RunLayout(tmp_path / 'run').report.relative_to(tmp_path)}"


def test_plan_prints_a_formatted_table_and_json_keeps_full_precision(tmp_path):
    path = tmp_path / "small.toml"
    path.write_text(small_scenario("small"))
    shown = run_cli("plan", path)
    assert shown.returncode == 0, shown.stderr
    rows = dict(line.split(None, 1) for line in shown.stdout.splitlines()[1:]
                if line.strip() and not line.strip().startswith("sampling"))
    as_json = json.loads(run_cli("plan", path, "--json").stdout.strip().splitlines()[-1])
    assert shown.stdout.splitlines()[0] == "plan small:"
    floats = [k for k, v in as_json.items() if isinstance(v, float)]
    assert "ik_median_ms" in floats and "motion_s" in floats
    for key in floats:
        if key.endswith("_ms"):  # wall-clock timings differ between the two runs
            assert re.fullmatch(r"\d+\.\d{3}", rows[key]), (key, rows[key])
        else:
            assert rows[key] == f"{as_json[key]:.3f}", (key, rows[key])
    for key, value in rows.items():
        assert not re.search(r"\d\.\d{4,}", value), (key, value)  # no raw float anywhere


def test_version_names_the_version_and_the_commit():
    shown = run_cli("--version")
    assert shown.returncode == 0 and shown.stderr == ""
    line = shown.stdout.strip()
    assert line.startswith(f"raptar-twin {raptar_twin.__version__} (")
    root = os.path.dirname(os.path.dirname(raptar_twin.__file__))
    git = shutil.which("git")
    if git is None or not os.path.exists(os.path.join(root, ".git")):
        assert line.endswith("(installed package)")
        return
    head = subprocess.run([git, "-C", root, "rev-parse", "HEAD"], capture_output=True,
                          text=True, check=True).stdout.strip()
    assert f"(git commit {head}" in line
