"""docs/own-code.md's examples are code a lab would run: each ``python`` block, extracted from the
markdown as written, runs in its own interpreter against ``raptar-twin serve-analyzer`` and must
report the twin's tone (level within 0.5 dB of the RF model, at the tone's frequency)."""

from __future__ import annotations

import os
import re
import subprocess
import sys
from collections.abc import Iterator

import pytest

from raptar_twin.rf import RfConfig

from .conftest import ROOT, serve_analyzer_process, standalone_tone_dbm

DOC = ROOT / "docs" / "own-code.md"
BLOCK = re.compile(r"^```python\n(.*?)^```$", re.S | re.M)
PEAK = re.compile(r"^peak (-?\d+\.\d+) dBm at (\d+\.\d+) GHz$", re.M)


def python_blocks() -> dict[str, str]:
    """The examples, named by the client they import."""
    blocks = BLOCK.findall(DOC.read_text(encoding="utf-8"))
    return {("qcodes" if "import qcodes" in b or "from qcodes" in b else "pyvisa"): b for b in blocks}


def test_the_page_has_one_qcodes_and_one_pyvisa_example():
    blocks = BLOCK.findall(DOC.read_text(encoding="utf-8"))
    assert len(blocks) == 2 and set(python_blocks()) == {"qcodes", "pyvisa"}


@pytest.fixture(scope="module")
def served() -> Iterator[str]:
    with serve_analyzer_process(0) as resource:
        yield resource


@pytest.mark.parametrize("client", ["qcodes", "pyvisa"])
def test_the_example_runs_and_reads_the_tone(served, client, tmp_path):
    if client == "qcodes":
        pytest.importorskip("qcodes", reason="QCoDeS is in the test extra; not installed here")
    env = {**os.environ, "VIRTUAL_PXA": served, "PYTHONPATH": str(ROOT)}
    done = subprocess.run([sys.executable, "-c", python_blocks()[client]], capture_output=True, text=True,
                          timeout=120, env=env, cwd=tmp_path)
    assert done.returncode == 0, done.stderr[-2000:]
    level_dbm, freq_ghz = map(float, PEAK.search(done.stdout).groups())
    assert abs(level_dbm - standalone_tone_dbm(0)) < 0.5, done.stdout
    assert abs(freq_ghz * 1e9 - RfConfig().freq_hz) <= 0.5e6, done.stdout
    if client == "pyvisa":
        assert done.stdout.splitlines()[0].startswith("Keysight Technologies,N9030B,")
        assert done.stdout.splitlines()[-1] == \
            '-113,"Undefined header;measurement CHP is not in :CONFigure:CATalog?"'
