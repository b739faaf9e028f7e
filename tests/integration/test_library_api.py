"""The public API as a notebook uses it: the README's "From Python" block, the run a campaign
leaves (identical records to the pre-library pipeline, file modes), and a fast import."""

from __future__ import annotations

import json
import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

import raptar_twin as rt
from raptar_twin.backends.protocols import ScanObserver, ScanObserverBase
from raptar_twin.records import PointRecord

from ..conftest import REPO_ROOT

FIXTURE = REPO_ROOT / "tests" / "fixtures" / "journal_table4_8cm_seed0.jsonl"
SCENARIO = "table4_8cm_20deg"  # 72 points
UMASK = 0o022
# Joint angles and positions may differ in the last bit between CPUs (numpy's and MuJoCo's SIMD
# and FMA paths): 1e-12 is far below any physical meaning and far above that float noise.
FLOAT_NOISE_ABS = 1e-12


def _readme_python_block() -> str:
    text = (REPO_ROOT / "README.md").read_text()
    section = text[text.index("## From Python"):]
    match = re.search(r"```python\n(.*?)```", section, re.S)
    assert match, "README has no python block under 'From Python'"
    return match.group(1)


def test_readme_from_python_block_runs_as_written(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    namespace: dict = {}
    exec(compile(_readme_python_block(), "README.md", "exec"), namespace)
    run = namespace["run"]
    assert run.summary["measured"] == 72 and run.summary["coverage"] == 1.0
    assert (tmp_path / "runs" / "from-python" / "maps-from-python.png").stat().st_size > 10_000
    assert type(namespace["fig"]).__name__ == "Figure"


class _Counting(ScanObserverBase):
    def __init__(self) -> None:
        self.started: list[int] = []
        self.finished: list[int] = []

    def on_point_start(self, point) -> None:
        self.started.append(point.index)

    def on_point(self, record, motion) -> None:
        self.finished.append(record.index)


@pytest.fixture(scope="module")
def seed0_run(tmp_path_factory):
    """The 8 cm scenario, seed 0, with the recording, under umask 022."""
    out = tmp_path_factory.mktemp("api") / "run"
    counting = _Counting()
    previous = os.umask(UMASK)
    try:
        run = rt.run_campaign(rt.load_scenario(SCENARIO), out=out, seed=0, observers=[counting],
                              progress=False)
    finally:
        os.umask(previous)
    return run, counting


def test_records_are_identical_to_the_pre_library_pipeline(seed0_run):
    run, _ = seed0_run
    expected = [PointRecord.from_json(line).deterministic_dict()
                for line in FIXTURE.read_text().splitlines()]
    actual = [r.deterministic_dict() for r in run.records]
    assert len(actual) == len(expected)
    for got, want in zip(actual, expected):
        assert got.keys() == want.keys()
        for key, value in want.items():
            if isinstance(value, float) or (isinstance(value, list) and value
                                            and isinstance(value[0], float)):
                assert got[key] == pytest.approx(value, rel=0, abs=FLOAT_NOISE_ABS), \
                    (want["index"], key)
            else:
                assert got[key] == value, (want["index"], key)


def test_observers_see_every_point_start_and_finish(seed0_run):
    run, counting = seed0_run
    assert isinstance(counting, ScanObserver)
    assert counting.started == counting.finished == [r.index for r in run.records]


def test_every_file_a_run_writes_has_the_umask_mode(seed0_run):
    run, _ = seed0_run
    paths = [p for p in run.run_dir.rglob("*")]
    names = {p.relative_to(run.run_dir).as_posix() for p in paths}
    assert {"journal.jsonl", "meta.json", "scenario.toml", "scan.csv", "reference.csv",
            "metrics.json", "report.md", "run.rrd", "plots/maps.png"} <= names
    for p in paths:
        mode = p.stat().st_mode & 0o777
        assert mode == (0o755 if p.is_dir() else 0o644), (p, oct(mode))


def test_open_run_reads_back_what_run_campaign_returned(seed0_run):
    run, _ = seed0_run
    again = rt.open_run(run.run_dir)
    assert again.records == run.records
    assert again.metrics == run.metrics
    assert {k: v for k, v in again.summary.items() if k != "wall_s"} == \
        {k: v for k, v in run.summary.items() if k != "wall_s"}
    assert again.wall_s is None and run.wall_s > 0
    assert again.completeness.complete


def test_a_run_carries_the_antenna_views_in_figures_metrics_and_report(seed0_run):
    run, _ = seed0_run
    figures = run.figures()
    assert {"grid_status", "maps", "cuts", "pattern3d", "error_histogram"} <= set(figures)
    maps = [ax for ax in figures["maps"].axes if ax.get_ylabel() == "theta (deg)"]
    assert [ax.get_ylim() for ax in maps] == [(0.0, 60.0)] * 3  # the sampled rings
    assert [ax.get_xlim() for ax in maps] == [(0.0, 340.0)] * 3
    # metrics.json's beam block agrees with the headline peak and has the E-plane width.
    [beam] = run.metrics["beam"]
    assert beam["radius_m"] == pytest.approx(0.08)
    assert beam["measured"]["peak_theta_deg"] == run.metrics["peak_theta_deg"]
    assert beam["measured"]["peak_phi_deg"] == run.metrics["peak_phi_deg"]
    measured = beam["measured"]["e_beamwidth_deg"]
    reference = beam["reference"]["e_beamwidth_deg"]
    assert 20.0 < measured < 120.0 and 20.0 < reference < 120.0
    assert beam["e_beamwidth_error_deg"] == pytest.approx(measured - reference)
    # One polarization: no co-polar reading in the H-plane, so no width there.
    assert beam["h_plane_reading"] is None
    assert beam["measured"]["h_beamwidth_deg"] is None
    assert beam["reference"]["h_beamwidth_deg"] is None and beam["h_beamwidth_error_deg"] is None
    text = (run.run_dir / "report.md").read_text()
    settings = text[text.index("## Measurement settings"):text.index("## Completeness")]
    assert run.scenario.description in settings
    assert "| centre frequency | 60.5 GHz |" in settings
    assert "| dwell | 20 s per point |" in settings
    # Peak: the strongest sample, as Table VI; then the beam direction refined from it.
    m = beam["measured"]
    assert (f"| 8 | ({m['peak_phi_deg']:.1f}, {m['peak_theta_deg']:.1f}) | "
            in text)
    assert f"| ({m['refined_peak_phi_deg']:.1f}, {m['refined_peak_theta_deg']:.1f}) |" in text
    assert {"plots/cuts.png", "plots/pattern3d.png"} <= {
        p.relative_to(run.run_dir).as_posix() for p in run.run_dir.rglob("*.png")}


def test_open_run_refuses_an_edited_scenario_copy(seed0_run, tmp_path):
    run, _ = seed0_run
    copy = tmp_path / "copy"
    copy.mkdir()
    for name in ("meta.json", "journal.jsonl", "metrics.json"):
        (copy / name).write_bytes((run.run_dir / name).read_bytes())
    (copy / "scenario.toml").write_text((run.run_dir / "scenario.toml").read_text() + "\n")
    with pytest.raises(rt.ScenarioError, match="scenario_hash"):
        rt.open_run(copy)


def test_public_names_resolve():
    for name in rt.__all__:
        assert getattr(rt, name) is not None, name
    with pytest.raises(AttributeError):
        rt.not_a_name  # noqa: B018


def _loaded_after(code: str) -> set[str]:
    probe = code + "; import sys, json; print(json.dumps(sorted(sys.modules)))"
    out = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True,
                         check=True, cwd=str(REPO_ROOT.parent)).stdout
    return set(json.loads(out.strip().splitlines()[-1]))


@pytest.mark.parametrize("code", [
    "import raptar_twin",
    "import raptar_twin as rt; rt.load_scenario('table4_8cm_20deg')",
    "from raptar_twin.cli import main",
])
def test_importing_and_loading_a_scenario_stay_light(code):
    heavy = {"mujoco", "ompl", "scipy.stats", "pyvisa", "franky", "rerun", "dask", "matplotlib"}
    assert not heavy & _loaded_after(code)


def test_validate_by_name_from_any_directory(tmp_path):
    out = subprocess.run([sys.executable, "-m", "raptar_twin", "validate", SCENARIO],
                         capture_output=True, text=True, cwd=tmp_path)
    assert out.returncode == 0, out.stderr
    assert "72 points" in out.stdout
    bad = subprocess.run([sys.executable, "-m", "raptar_twin", "validate", "no_such_scenario"],
                         capture_output=True, text=True, cwd=tmp_path)
    assert bad.returncode == 2 and "Traceback" not in bad.stderr
    assert bad.stderr.count("\n") == 1 and SCENARIO in bad.stderr  # lists the shipped names
    assert Path(rt.load_scenario(SCENARIO).source).name == f"{SCENARIO}.toml"
