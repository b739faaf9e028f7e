"""run.nc of a real twin run: readable with plain xarray, equal to the journal point for point,
rebuilt by `report`, and exported through the CLI."""

from __future__ import annotations

import json
import shutil
import subprocess
import sys

import numpy as np
import pytest

import raptar_twin as rt
from raptar_twin.records import STATUSES

from ..cli_helpers import run_cli

PLAIN_XARRAY = """
import json, sys
sys.modules["raptar_twin"] = None  # prove the file needs nothing of the project
import xarray as xr
ds = xr.open_dataset(sys.argv[1], engine="h5netcdf")
cells = ds[["power_dbm", "scan_index"]].sel(polarization="theta").to_dataframe().dropna()
print(json.dumps({"units": ds.power_dbm.attrs["units"], "scenario": ds.attrs["scenario"],
                  "power": {str(int(r.scan_index)): float(r.power_dbm)
                            for r in cells.itertuples()}}))
"""


@pytest.fixture
def run_dir(finished_8cm, tmp_path):
    copy = tmp_path / "run"
    shutil.copytree(finished_8cm, copy)
    return copy


def test_run_nc_opens_with_plain_xarray_and_equals_the_journal(run_dir):
    out = subprocess.run([sys.executable, "-c", PLAIN_XARRAY, str(run_dir / "run.nc")],
                         capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    plain = json.loads(out.stdout)
    assert plain["units"] == "dBm" and plain["scenario"] == "table4_8cm_20deg"
    run = rt.open_run(run_dir)
    measured = {str(r.index): r.power_dbm for r in run.records if r.valid}
    assert plain["power"] == measured


def test_the_dataset_holds_every_record_field_and_the_metrics_agree(run_dir):
    run = rt.open_run(run_dir)
    ds = run.dataset
    for r in run.records:
        cell = ds.sel(radius_m=r.radius_m, theta_deg=r.theta_deg, phi_deg=r.phi_deg,
                      polarization="theta")
        assert int(cell.scan_index) == r.index and STATUSES[int(cell.status)] == r.status
        assert float(cell.lab_time_s) == r.lab_time_s
        assert cell.q_rad.values.tolist() == list(r.q_rad)
        assert cell.probe_position_true_m.values.tolist() == list(r.probe_position_true_m)
    assert float(np.nanmean(np.abs(ds.error_db.values))) == pytest.approx(run.metrics["mae_db"])
    assert ds.attrs["seed"] == run.meta["seed"]
    assert json.loads(ds.attrs["versions"]) == run.meta["versions"]
    # The analyzer's settings, as the scenario gave them (its own [acquisition] or defaults).
    a = run.scenario.acquisition
    assert (ds.attrs["vbw_hz"], ds.attrs["sweep_points"]) == (a.vbw_hz, a.sweep_points) == (
        1e6, 1001)
    assert (ds.attrs["rbw_hz"], ds.attrs["span_hz"], ds.attrs["dwell"]) == (1e6, 20e6, "fixed")
    assert ds.attrs["Conventions"] == "CF-1.10"


def test_report_rebuilds_run_nc(run_dir):
    (run_dir / "run.nc").unlink()
    result = run_cli("report", run_dir)
    assert result.returncode == 0, result.stderr
    assert rt.open_run(run_dir).dataset.sizes["phi_deg"] == 18


def test_the_csv_export_is_a_reference_that_matches_itself(run_dir, tmp_path):
    out = tmp_path / "pattern.csv"
    result = run_cli("export", run_dir, "--format", "csv", "--out", out)
    assert result.returncode == 0, result.stderr
    report = run_cli("report", run_dir, "--reference", out)
    assert report.returncode == 0, report.stderr
    assert "mae 0.000 dB" in report.stdout and "covers 72 of 72" in report.stdout


def test_an_export_of_something_that_is_not_a_run_is_one_line(tmp_path):
    result = run_cli("export", tmp_path, "--format", "cst")
    assert result.returncode == 2
    assert result.stderr.count("\n") == 1 and "meta.json" in result.stderr
