"""Nothing hangs, nothing grows without bound: through the CLI, as a user would meet it. A grid
step that would make billions of points is refused before a point is built; a mesh, pattern,
scenario, station, reference or journal that is a FIFO, a character device or a link to one
is refused before it is read (a FIFO would block forever, /dev/zero never ends). Each refusal
is one line (exit 2) within seconds, and every existing file keeps its bytes."""

from __future__ import annotations

import os
import time
from pathlib import Path

import pytest

from raptar_twin.campaign.journal import JOURNAL_NAME

from ..cli_helpers import run_cli, small_scenario
from .adversarial import REFUSAL_TIMEOUT_S, copy_run, refused, tree

#: A refusal is prompt; the CLI's start-up is most of this.
PROMPT_S = 20.0


def _cli(*args):
    t0 = time.monotonic()
    result = run_cli(*args, timeout_s=REFUSAL_TIMEOUT_S)
    assert time.monotonic() - t0 < PROMPT_S, f"{args}: {time.monotonic() - t0:.1f} s"
    return result


def _special(path: Path, kind: str) -> Path:
    """``path`` made a FIFO, or a link to /dev/zero or /dev/urandom."""
    if kind == "fifo":
        os.mkfifo(path)
    else:
        path.symlink_to(f"/dev/{kind}")
    return path


SPECIALS = ["fifo", "zero", "urandom"]
NEEDLE = {"fifo": "is a FIFO", "zero": "is a character device",
          "urandom": "is a character device"}


@pytest.mark.parametrize("field,value", [
    ("dtheta_deg", "1e-9"), ("dtheta_deg", "5e-324"), ("dphi_deg", "1e-9")])
def test_a_grid_step_that_would_make_billions_of_points_is_refused_before_building(
        tmp_path, field, value):
    other = "dphi_deg = 20" if field == "dtheta_deg" else "dtheta_deg = 20"
    scenario = tmp_path / "fine.toml"
    scenario.write_text(f'name = "fine"\n[[grid.shells]]\nradius_m = 0.08\n{other}\n'
                        f"theta_max_deg = 60\n{field} = {value}\n")
    before = tree(tmp_path)
    refused(_cli("validate", scenario), str(scenario), f"grid.shells[0].{field}", "100000")
    assert tree(tmp_path) == before


@pytest.mark.parametrize("kind", SPECIALS)
def test_a_mesh_that_is_a_fifo_or_a_device_is_refused_before_it_is_read(tmp_path, kind):
    mesh = _special(tmp_path / "part.stl", kind)
    scenario = tmp_path / "mesh.toml"
    scenario.write_text(small_scenario("mesh") + f"""
[[rig.objects]]
name = "part"
shape = "mesh"
mesh = "{mesh.name}"
frame = "world"
position_m = [0.6, -0.4, 0.1]
""")
    before = tree(tmp_path)
    refused(_cli("validate", scenario), str(scenario), "mesh", str(mesh), NEEDLE[kind])
    assert tree(tmp_path) == before


@pytest.mark.parametrize("kind", SPECIALS)
def test_a_pattern_file_that_is_a_fifo_or_a_device_is_refused_before_it_is_read(tmp_path, kind):
    pattern = _special(tmp_path / "dut.csv", kind)
    scenario = tmp_path / "pattern.toml"
    scenario.write_text(small_scenario("pattern") + f'[rf]\ndut_pattern_file = "{pattern}"\n')
    before = tree(tmp_path)
    refused(_cli("run", scenario, "--out", tmp_path / "run", "--no-rrd"), str(pattern),
            NEEDLE[kind])
    assert tree(tmp_path) == before  # no run directory either


@pytest.mark.parametrize("kind", SPECIALS)
def test_a_scenario_station_or_profile_file_that_is_a_fifo_or_a_device_is_refused(tmp_path,
                                                                                   kind):
    special = _special(tmp_path / "input.toml", kind)
    before = tree(tmp_path)
    refused(_cli("validate", special), str(special), NEEDLE[kind])
    refused(_cli("station", "--station", special), str(special), NEEDLE[kind])
    refused(_cli("run", "table4_8cm_20deg", "--profile", special, "--out", tmp_path / "run"),
            str(special), NEEDLE[kind])
    assert tree(tmp_path) == before


@pytest.mark.parametrize("kind", SPECIALS)
def test_a_journal_that_is_a_fifo_or_a_device_is_refused_by_every_command(
        finished_8cm, tmp_path, kind):
    run = copy_run(finished_8cm, tmp_path / "run")
    (run / JOURNAL_NAME).unlink()
    _special(run / JOURNAL_NAME, kind)
    before = tree(tmp_path)
    journal = str(run / JOURNAL_NAME)
    refused(_cli("status", run), journal)
    refused(_cli("report", run), journal)
    refused(_cli("run", "table4_8cm_20deg", "--resume", run, "--no-rrd"), journal)
    refused(_cli("export", run, "--format", "csv", "--out", tmp_path / "out.csv"), journal)
    assert tree(tmp_path) == before


@pytest.mark.parametrize("kind", SPECIALS)
def test_a_reference_file_that_is_a_fifo_or_a_device_is_refused(finished_8cm, tmp_path, kind):
    run = copy_run(finished_8cm, tmp_path / "run")
    reference = _special(tmp_path / "reference.csv", kind)
    before = tree(tmp_path)
    refused(_cli("report", run, "--reference", reference), str(reference), NEEDLE[kind])
    assert tree(tmp_path) == before
