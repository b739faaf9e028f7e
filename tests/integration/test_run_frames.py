"""A finished run is read, not rebuilt: ``report`` reads the DUT and probe frames the run
recorded (frames.json) and imports no MuJoCo; a run without the record (made before it was
written) reports identically, with the frames rebuilt from the nominal cell."""

from __future__ import annotations

import json
import shutil
import subprocess
import sys

import pytest

import raptar_twin as rt
from raptar_twin.analysis.run_frames import read_run_frames
from raptar_twin.run_layout import RunLayout

pytestmark = pytest.mark.slow  # reports of a whole campaign

OUTPUTS = (RunLayout.REPORT, RunLayout.METRICS, RunLayout.REFERENCE, RunLayout.SCAN_CSV)


@pytest.fixture
def run_copy(finished_8cm, tmp_path):
    run_dir = tmp_path / "run"
    shutil.copytree(finished_8cm, run_dir)
    return run_dir


def _outputs(run_dir) -> dict[str, bytes]:
    return {name: (run_dir / name).read_bytes() for name in OUTPUTS}


def _report_in_subprocess(run_dir, *args: str) -> list[str]:
    """Report ``run_dir`` through the CLI in a fresh interpreter; the modules it imported."""
    code = ("import sys\nfrom raptar_twin.cli import main\n"
            f"assert main(['report', {str(run_dir)!r}, *{list(args)!r}]) == 0\n"
            "print('imported:', *sorted(m for m in sys.modules if m.split('.')[0] == 'mujoco'))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True).stdout.splitlines()
    assert out[-1].startswith("imported:"), out
    return out[-1].split()[1:]


def test_a_run_records_its_frames(run_copy):
    frames = read_run_frames(RunLayout(run_copy))
    assert frames is not None
    records = rt.open_run(run_copy).records
    assert frames.covers(rt.open_run(run_copy).scenario.hash, records)


@pytest.mark.parametrize("args", [(), ("--reference-at", "executed")])
def test_report_of_a_finished_run_imports_no_mujoco(run_copy, args):
    assert _report_in_subprocess(run_copy, *args) == []


@pytest.mark.parametrize("reference_at", ["commanded", "executed"])
def test_a_run_without_the_record_reports_identically(run_copy, reference_at):
    rt.report_run(run_copy, reference_at=reference_at)
    recorded = _outputs(run_copy)
    frames = RunLayout(run_copy).frames
    kept = frames.read_bytes()
    frames.unlink()
    rt.report_run(run_copy, reference_at=reference_at)
    assert _outputs(run_copy) == recorded
    assert frames.read_bytes() == kept  # rebuilt to the same record


def test_a_record_of_another_scenario_or_unreadable_is_rebuilt(run_copy):
    rt.report_run(run_copy)
    recorded = _outputs(run_copy)
    layout = RunLayout(run_copy)
    data = json.loads(layout.frames.read_text())
    data["scenario_hash"] = "0" * 64
    data["dut_pose"][0][3] += 1.0  # a wrong pose that must not be used
    layout.frames.write_text(json.dumps(data))
    rt.report_run(run_copy)
    assert _outputs(run_copy) == recorded
    layout.frames.write_text("{not json")
    rt.report_run(run_copy)
    assert _outputs(run_copy) == recorded
