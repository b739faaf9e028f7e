"""A refused command leaves every existing file byte-identical, and input that cannot make a
sensible run is refused in one line (exit 2) before anything is written."""

from __future__ import annotations

import fcntl
import shutil

import pytest

from ..cli_helpers import run_cli
from ..conftest import scenario_path

SCENARIO = "table4_8cm_20deg"


def _snapshot(run_dir) -> dict[str, bytes]:
    return {p.relative_to(run_dir).as_posix(): p.read_bytes()
            for p in sorted(run_dir.rglob("*")) if p.is_file()}


@pytest.fixture
def finished(finished_8cm):
    """A finished run of SCENARIO, with run.rrd (shared: copy it before changing anything)."""
    return finished_8cm


@pytest.fixture
def run_copy(finished, tmp_path):
    copy = tmp_path / "run"
    shutil.copytree(finished, copy)
    return copy


def _refused(result, *needles: str) -> None:
    assert result.returncode == 2, result.stdout + result.stderr
    assert result.stderr.count("\n") == 1 and "Traceback" not in result.stderr
    for needle in needles:
        assert needle in result.stderr, result.stderr


def test_a_run_into_a_finished_run_directory_touches_nothing(run_copy):
    before = _snapshot(run_copy)
    _refused(run_cli("run", SCENARIO, "--out", run_copy), "already holds a run")
    assert _snapshot(run_copy) == before  # run.rrd included


def test_resuming_with_another_scenario_touches_nothing(run_copy, tmp_path):
    other = tmp_path / "other.toml"
    other.write_text(scenario_path(SCENARIO).read_text().replace("[0, 20, 40, 60]", "[0, 20]"))
    before = _snapshot(run_copy)
    _refused(run_cli("run", other, "--resume", run_copy), "scenario_hash")
    assert _snapshot(run_copy) == before


def test_a_second_run_while_one_is_in_progress_touches_nothing(run_copy):
    before = _snapshot(run_copy)
    with open(run_copy / "journal.jsonl", "rb") as fh:  # what a running raptar-twin holds
        fcntl.flock(fh.fileno(), fcntl.LOCK_EX)
        _refused(run_cli("run", SCENARIO, "--resume", run_copy), "in use")
    assert _snapshot(run_copy) == before


def test_report_refuses_an_edited_scenario_copy_and_a_missing_meta(run_copy):
    (run_copy / "scenario.toml").write_text(
        (run_copy / "scenario.toml").read_text().replace("[0, 20, 40, 60]", "[0, 20]"))
    before = _snapshot(run_copy)
    _refused(run_cli("report", run_copy), "scenario_hash")
    assert _snapshot(run_copy) == before
    (run_copy / "meta.json").unlink()
    before = _snapshot(run_copy)
    _refused(run_cli("report", run_copy), "meta.json")
    assert _snapshot(run_copy) == before


def test_report_refuses_a_reference_that_is_a_directory(run_copy, tmp_path):
    before = _snapshot(run_copy)
    result = run_cli("report", run_copy, "--reference", tmp_path)
    assert result.returncode == 2 and "Traceback" not in result.stderr
    assert _snapshot(run_copy) == before


@pytest.mark.parametrize("edit,field", [
    (('name = "table4_8cm_20deg"', 'name = "../../x"'), "name"),
    (('name = "table4_8cm_20deg"', 'name = "two\\nlines"'), "name"),
    (("dphi_deg = 20", "dphi_deg = 3.3527612686157227e-07"), "grid.shells"),  # 2^30 steps
    (("[rig]", "[acquisition]\ndwell_s = 0\n\n[rig]"), "acquisition.dwell_s"),
])
def test_unusable_scenarios_are_refused_before_any_run(tmp_path, edit, field):
    text = scenario_path(SCENARIO).read_text()
    assert edit[0] in text
    path = tmp_path / "bad.toml"
    path.write_text(text.replace(*edit))
    _refused(run_cli("validate", path), f"{path}: {field}")
    _refused(run_cli("run", path, "--out", tmp_path / "run"), field)
    assert not (tmp_path / "run").exists() and not (tmp_path / "runs").exists()


@pytest.mark.parametrize("edit,field", [
    (("radius_m = 0.08", "radius_m = 1" + "0" * 400), "grid.shells[0].radius_m: must be a number "
                                                       "of sensible size"),
    (("[rig]", "[rf]\ntx_power_dbm = 1" + "0" * 400 + "\n\n[rig]"), "rf.tx_power_dbm"),
    (("[rig]", '[rf]\nnear_field_enabled = true\nprobe_pattern_file = "horn.csv"\n\n[rig]'),
     "near_field_enabled needs the built-in aperture probe"),
])
def test_oversized_numbers_and_contradictory_rf_are_one_line_errors(tmp_path, edit, field):
    text = scenario_path(SCENARIO).read_text()
    path = tmp_path / "bad.toml"
    path.write_text(text.replace(*edit))
    _refused(run_cli("validate", path), field)


def test_validate_refuses_an_endless_file_unread():
    _refused(run_cli("validate", "/dev/zero"), "/dev/zero: is a character device")


def test_a_run_that_measures_nothing_exits_1_and_keeps_its_journal(tmp_path):
    text = scenario_path(SCENARIO).read_text().replace(
        "[rig]", "[acquisition]\npower_min_dbm = 0.0\npower_max_dbm = 10.0\n\n[rig]")
    path = tmp_path / "deaf.toml"
    path.write_text(text)
    result = run_cli("run", path, "--out", tmp_path / "run", "--no-rrd")
    assert result.returncode == 1, result.stdout + result.stderr
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and "measured no valid point" in lines[0] and "72 invalid" in lines[0]
    assert (tmp_path / "run" / "journal.jsonl").read_bytes().count(b"\n") == 72


def _reference_rows(run_dir, keep: int, power_dbm: float | None = None) -> str:
    lines = (run_dir / "reference.csv").read_text().splitlines()
    rows = lines[1:1 + keep]
    if power_dbm is not None:
        rows = [",".join(row.split(",")[:3] + [repr(power_dbm)]) for row in rows]
    return "\n".join([lines[0], *rows]) + "\n"


def test_a_reference_covering_few_points_is_refused_unless_allowed(run_copy, tmp_path):
    partial = tmp_path / "partial.csv"
    partial.write_text(_reference_rows(run_copy, 4))
    before = _snapshot(run_copy)
    _refused(run_cli("report", run_copy, "--reference", partial), "covers 4 of the run's 72")
    assert _snapshot(run_copy) == before
    allowed = run_cli("report", run_copy, "--reference", partial,
                      "--min-reference-coverage", "0.05")
    assert allowed.returncode == 0, allowed.stderr
    assert "covers 4 of 72 measured points" in allowed.stdout
    unrelated = tmp_path / "unrelated.csv"
    unrelated.write_text("phi_deg,theta_deg,radius_m,power_dbm\n7,7,0.5,-30\n")
    _refused(run_cli("report", run_copy, "--reference", unrelated, "--min-reference-coverage",
                     "0"), "covers 0 of the run's 72")


def test_implausible_reference_powers_are_refused(run_copy, tmp_path):
    absurd = tmp_path / "absurd.csv"
    absurd.write_text(_reference_rows(run_copy, 72, power_dbm=1e9))
    before = _snapshot(run_copy)
    _refused(run_cli("report", run_copy, "--reference", absurd), "row 1.power_dbm")
    assert _snapshot(run_copy) == before


def test_serve_analyzer_on_a_busy_or_impossible_port_is_one_line(tmp_path):
    import socket

    with socket.socket() as busy:
        busy.bind(("127.0.0.1", 0))
        busy.listen()
        port = busy.getsockname()[1]
        _refused(run_cli("serve-analyzer", "--port", str(port), timeout_s=30), "cannot listen")
    _refused(run_cli("serve-analyzer", "--port", "70000", timeout_s=30), "--port: must be in")
    _refused(run_cli("serve-analyzer", "--host", "no.such.host.invalid", timeout_s=30),
             "cannot listen")


def test_a_run_directory_the_file_system_refuses_is_one_line(tmp_path):
    """(A read-only directory is refused the same way for a normal user; root writes anyway.)"""
    blocker = tmp_path / "not_a_directory"
    blocker.write_text("a file where the run directory's parent should be\n")
    _refused(run_cli("run", SCENARIO, "--out", blocker / "run", "--no-rrd"), str(blocker))
    assert blocker.read_text() == "a file where the run directory's parent should be\n"


@pytest.mark.parametrize("line", ["antenna_reference_m = [5.0, 5.0, 5.0]",
                                  "dut_fixture_center_m = [1e300, 0.17, 0.07]",
                                  "antenna_reference_m = [1.2, 0.0, 0.125]"])
def test_cell_geometry_out_of_the_robots_reach_is_refused(tmp_path, line):
    text = scenario_path(SCENARIO).read_text().replace("riser = false", f"riser = false\n{line}")
    path = tmp_path / "far.toml"
    path.write_text(text)
    _refused(run_cli("validate", path), f"{path}: rig.{line.split(' = ')[0]}")
