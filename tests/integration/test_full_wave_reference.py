"""``report --reference`` with full-wave far-field exports and other runs' datasets, through the
CLI on real twin runs; and the radius convergence of the 13-radius campaign."""

from __future__ import annotations

import json
import shutil
import struct

import numpy as np
import pytest
import xarray as xr

import raptar_twin as rt
from raptar_twin.rf.pattern_io import (
    write_cst_farfield,
    write_hfss_csv,
    write_hfss_ffd,
)
from raptar_twin.rf.patterns import DutPattern, TablePattern, sample_pattern
from raptar_twin.scenario.loader import load_scenario

from ..cli_helpers import run_cli

pytestmark = pytest.mark.slow  # whole campaigns
MAE_TOL_DB = 0.05  # a far-field export of the twin's own DUT reproduces its reference's MAE
OFFSET_DB = 2.0


def _snapshot(run_dir) -> dict[str, bytes]:
    return {p.relative_to(run_dir).as_posix(): p.read_bytes()
            for p in sorted(run_dir.rglob("*")) if p.is_file()}


def _refused(result, *needles: str) -> None:
    assert result.returncode == 2, result.stdout + result.stderr
    assert result.stderr.count("\n") == 1 and "Traceback" not in result.stderr, result.stderr
    for needle in needles:
        assert needle in result.stderr, result.stderr


@pytest.fixture(scope="module")
def run_dir(finished_8cm, tmp_path_factory):
    copy = tmp_path_factory.mktemp("full_wave") / "run"
    shutil.copytree(finished_8cm, copy)
    return copy


@pytest.fixture(scope="module")
def dut_exports(run_dir, tmp_path_factory):
    """The twin's DUT pattern, tabulated every degree, through each of the project's writers;
    and the same pattern 2 dB stronger (a reference that must change the result)."""
    scenario = load_scenario(run_dir / "scenario.toml")
    pattern = sample_pattern(DutPattern.from_config(scenario.rf), 1.0, 1.0)
    stronger = TablePattern(pattern.theta_deg, pattern.phi_deg,
                            pattern.gain_dbi_grid + OFFSET_DB, "stronger")
    out = tmp_path_factory.mktemp("exports")
    freq = scenario.rf.freq_hz
    files = {"cst": out / "dut_farfield.txt", "hfss-csv": out / "dut_hfss.csv",
             "hfss-ffd": out / "dut.ffd", "stronger": out / "stronger.ffd"}
    write_cst_farfield(files["cst"], pattern)
    write_hfss_csv(files["hfss-csv"], pattern, freq)
    write_hfss_ffd(files["hfss-ffd"], pattern, freq)
    write_hfss_ffd(files["stronger"], stronger, freq)
    return files


def _metrics(run_dir) -> dict:
    return json.loads((run_dir / "metrics.json").read_text())


def test_cst_and_hfss_exports_of_the_twin_dut_reproduce_the_built_in_reference(run_dir,
                                                                             dut_exports):
    built_in = run_cli("report", run_dir)
    assert built_in.returncode == 0, built_in.stderr
    base = _metrics(run_dir)
    assert base["reference"]["type"] == "twin" and base["mae_db"] > 0.2
    with xr.open_dataset(run_dir / "run.nc") as ds:
        base_ref = ds["reference_dbm"].sel(polarization="theta").values.copy()
    for kind in ("cst", "hfss-csv", "hfss-ffd"):
        path = dut_exports[kind]
        result = run_cli("report", run_dir, "--reference", path)
        assert result.returncode == 0, result.stderr
        assert f"{path}: " in result.stdout and "covers 72 of 72" in result.stdout
        metrics = _metrics(run_dir)
        assert metrics["mae_db"] == pytest.approx(base["mae_db"], abs=MAE_TOL_DB), kind
        assert metrics["rmse_db"] == pytest.approx(base["rmse_db"], abs=MAE_TOL_DB), kind
        assert metrics["reference"]["file"] == str(path)
        assert metrics["reference"]["type"] == kind
        report = (run_dir / "report.md").read_text()
        assert f"Reference: `{path}`" in report and f"(type `{kind}`)" in report
        with xr.open_dataset(run_dir / "run.nc") as ds:
            assert ds.attrs["reference_type"] == kind and ds.attrs["reference_file"] == str(path)
    # The export is what the reference is made of: a 2 dB stronger DUT raises every
    # expected power by 2 dB at every pose.
    result = run_cli("report", run_dir, "--reference", dut_exports["stronger"])
    assert result.returncode == 0, result.stderr
    with xr.open_dataset(run_dir / "run.nc") as ds:
        stronger_ref = ds["reference_dbm"].sel(polarization="theta").values
    sampled = np.isfinite(base_ref)
    assert sampled.sum() == 72
    assert stronger_ref[sampled] - base_ref[sampled] == pytest.approx(OFFSET_DB, abs=1e-6)


def test_another_runs_dataset_is_a_reference(run_dir, tmp_path):
    other = tmp_path / "other" / "run.nc"
    other.parent.mkdir()
    shutil.copy(run_dir / "run.nc", other)
    result = run_cli("report", run_dir, "--reference", other)
    assert result.returncode == 0, result.stderr
    metrics = _metrics(run_dir)
    assert metrics["reference"]["type"] == "run-nc"
    assert metrics["mae_db"] == pytest.approx(0.0, abs=1e-9)  # the run against itself
    assert metrics["pearson"] == pytest.approx(1.0)


def _cst_rows(dut_exports) -> list[str]:
    return dut_exports["cst"].read_text().splitlines()


@pytest.mark.parametrize("case", ["missing_column", "nan", "duplicate", "ffd_nan",
                                  "power_missing_column", "power_duplicate", "bad_type",
                                  "bad_threshold"])
def test_bad_reference_files_are_refused_in_one_line_and_touch_nothing(finished_8cm, dut_exports,
                                                                        tmp_path, case):
    copy = tmp_path / "run"
    shutil.copytree(finished_8cm, copy)
    rows = _cst_rows(dut_exports)
    bad = tmp_path / "bad.txt"
    args: tuple[str, ...] = ()
    if case == "missing_column":
        bad.write_text("\n".join(rows[:2] + [" ".join(r.split()[:2]) for r in rows[2:]]) + "\n")
        needle = "line 3: expected >= 3 columns"
    elif case == "nan":
        bad.write_text("\n".join(rows[:40] + [rows[40].rsplit(None, 1)[0] + "  nan"]
                                 + rows[41:]) + "\n")
        needle = "line 41: Abs(Gain) must be finite"
    elif case == "duplicate":
        bad.write_text("\n".join(rows + [rows[10]]) + "\n")
        needle = f"line {len(rows) + 1}: direction"
    elif case == "ffd_nan":
        bad = tmp_path / "bad.ffd"
        lines = dut_exports["hfss-ffd"].read_text().splitlines()
        lines[100] = "nan 0 0 0"
        bad.write_text("\n".join(lines) + "\n")
        needle = "line 101: field must be finite"
    elif case == "power_missing_column":
        bad = tmp_path / "power.csv"
        bad.write_text("\n".join(",".join(r.split(",")[:3])
                                 for r in (copy / "reference.csv").read_text().splitlines()) + "\n")
        needle = "missing column 'power_dbm'"
    elif case == "power_duplicate":
        bad = tmp_path / "power.csv"
        lines = (copy / "reference.csv").read_text().splitlines()
        bad.write_text("\n".join(lines + [lines[5]]) + "\n")
        needle = "row 73: duplicate point"
    elif case == "bad_type":
        bad = dut_exports["cst"]
        args = ("--reference-type", "feko")
        needle = "unknown reference type 'feko'"
    else:
        bad = dut_exports["cst"]
        args = ("--convergence-threshold-db", "-1")
        needle = "convergence_threshold_db: must be a finite number > 0 dB"
    before = _snapshot(copy)
    _refused(run_cli("report", copy, "--reference", bad, *args), needle)
    assert _snapshot(copy) == before


def _png_size(path) -> tuple[int, int]:
    data = path.read_bytes()
    assert data[:8] == b"\x89PNG\r\n\x1a\n"
    return struct.unpack(">II", data[16:24])


@pytest.mark.extended  # the whole 13-radius campaign and its report: minutes
def test_the_13_radius_campaign_names_its_convergence_radius(tmp_path):
    run_dir = tmp_path / "r13"
    result = run_cli("run", "campaign_13_radii", "--out", run_dir, "--no-rrd", timeout_s=1800)
    assert result.returncode == 0, result.stderr
    convergence = _metrics(run_dir)["radius_convergence"]
    radii = [0.03, 0.04, 0.05, 0.06, 0.07, 0.08, 0.09, 0.1, 0.11, 0.12, 0.13, 0.14, 0.15]
    steps = convergence["steps"]
    assert [(s["radius_from_m"], s["radius_to_m"]) for s in steps] == list(zip(radii, radii[1:]))
    # 20 deg and 15 deg grids share theta 0 and 60 at phi multiples of 60 deg; 5 cm also
    # holds a 10 deg shell, which shares theta 30 and 60 (and 0 at 4 cm) with the 15 deg grids.
    assert all(s["directions"] >= 12 for s in steps)
    assert all(0 <= s["mae_db"] <= s["max_db"] for s in steps)
    radius = convergence["convergence_radius_m"]
    assert convergence["threshold_db"] == 0.5 and radius in radii[:-1]
    k = radii.index(radius)
    assert all(s["mae_db"] < 0.5 for s in steps[k:])
    assert k == 0 or steps[k - 1]["mae_db"] >= 0.5
    report = (run_dir / "report.md").read_text()
    assert "## Radius convergence" in report
    assert f"Converged from r = {radius * 100:g} cm" in report
    assert "![convergence](plots/convergence.png)" in report
    assert _png_size(run_dir / "plots" / "convergence.png") == (1050, 660)  # 7 x 4.4 in, 150 dpi
    with xr.open_dataset(run_dir / "run.nc") as ds:
        assert ds.attrs["convergence_radius_m"] == pytest.approx(radius)
        assert json.loads(ds.attrs["radius_convergence"]) == steps
    assert rt.open_run(run_dir).convergence.convergence_radius_m == radius  # the same in Python
    # A tighter threshold (the report's --convergence-threshold-db computes the same): the
    # radius moves out to where the algebra of the steps puts it.
    tight = rt.radius_convergence(rt.open_run(run_dir).records, 0.2)
    below = [s["mae_db"] < 0.2 for s in steps]
    k = len(below)
    while k > 0 and below[k - 1]:
        k -= 1
    assert tight.threshold_db == 0.2
    assert tight.convergence_radius_m == (radii[k] if k < len(below) else None)
