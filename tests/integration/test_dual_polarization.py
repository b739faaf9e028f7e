"""A dual-polarization campaign on the twin: the 8 cm scenario measured with the probe's E-field
along e_theta and, rolled 90 deg about boresight, along e_phi. Complete for both, the cross-polar
reading on boresight at the DUT's declared discrimination, run.nc holding both equal to the
journal, and a SIGKILL between a point's two readings resumed without losing or doubling one."""

from __future__ import annotations

import json
import math
import os
import signal
import subprocess
import sys
import time

import pytest

import raptar_twin as rt
from raptar_twin.campaign.journal import JOURNAL_NAME, read_journal
from raptar_twin.records import STATUSES, TERMINAL_STATUSES

from ..cli_helpers import run_cli

pytestmark = pytest.mark.slow  # three campaign sessions of 144 measurements

SCENARIO = "table4_8cm_20deg_dualpol"
POINTS = 72
POLARIZATIONS = ("theta", "phi")
#: Kill once this many measurements are journaled and the count is odd: a point's first
#: polarization is on disk, its second one in progress.
KILL_AFTER = 41

PLAIN_XARRAY = """
import json, sys
sys.modules["raptar_twin"] = None  # the file needs nothing of the project
import xarray as xr
ds = xr.open_dataset(sys.argv[1], engine="h5netcdf")
out = {"polarization": ds.polarization.values.tolist(), "power": {}, "total": {}}
for pol in out["polarization"]:
    cells = ds[["power_dbm", "scan_index"]].sel(polarization=pol).to_dataframe().dropna()
    out["power"][pol] = {str(int(r.scan_index)): float(r.power_dbm) for r in cells.itertuples()}
index = ds.scan_index.sel(polarization="theta").to_dataframe().reset_index()
total = ds.total_power_dbm.to_dataframe().reset_index().merge(index)
out["total"] = {str(int(r.scan_index)): float(r.total_power_dbm) for r in total.itertuples()}
print(json.dumps(out))
"""


@pytest.fixture(scope="module")
def whole(tmp_path_factory):
    run_dir = tmp_path_factory.mktemp("dualpol") / "whole"
    result = run_cli("run", SCENARIO, "--out", run_dir, "--no-rrd", "--json")
    assert result.returncode == 0, result.stderr[-2000:]
    return run_dir


def _by_key(records):
    return {r.scan_key: r for r in records if r.status in TERMINAL_STATUSES}


def test_every_point_is_measured_once_in_each_polarization(whole):
    records = read_journal(whole / JOURNAL_NAME).records
    settled = [r.scan_key for r in records if r.status in TERMINAL_STATUSES]
    assert sorted(settled) == sorted((i, p) for i in range(POINTS) for p in POLARIZATIONS)
    assert all(r.status == "measured" for r in records if r.status in TERMINAL_STATUSES)
    run = rt.open_run(whole)
    assert run.completeness.complete and run.completeness.expected == 2 * POINTS
    metrics = json.loads((whole / "metrics.json").read_text())
    assert metrics["completeness"]["complete"] is True
    assert metrics["completeness"]["expected"] == 2 * POINTS
    pol = metrics["polarization"]
    assert pol["theta"]["measured"] == pol["phi"]["measured"] == POINTS
    assert metrics["measured"] == POINTS and metrics["points"] == POINTS  # headline: co-polar
    # Both readings of a point are back to back: the roll is the only move between them.
    order = [r.scan_key for r in records]
    assert all(order[2 * k][0] == order[2 * k + 1][0] for k in range(POINTS))
    report_md = (whole / "report.md").read_text()
    assert "## Co- and cross-polar" in report_md
    # The completeness table counts readings, as its "expected" column does.
    assert f"| {2 * POINTS} | {2 * POINTS} | 1.000 |" in report_md


def test_the_cross_polar_reading_on_boresight_is_the_declared_discrimination(whole):
    scenario = rt.load_scenario(SCENARIO)
    declared_db = -scenario.rf.cross_pol_floor_db
    by_key = _by_key(read_journal(whole / JOURNAL_NAME).records)
    co, cross = by_key[(0, "theta")], by_key[(0, "phi")]  # theta 0, phi 0: E along the DUT's
    assert (co.theta_deg, co.phi_deg) == (0.0, 0.0)
    assert co.power_dbm - cross.power_dbm == pytest.approx(declared_db, abs=1.0)
    metrics = json.loads((whole / "metrics.json").read_text())["polarization"]
    assert metrics["boresight_xpd_db"] == pytest.approx(declared_db, abs=1.0)
    assert metrics["declared_xpd_db"] == declared_db
    # On the pole the probe only rolls: the co-polar reading falls as the roll turns the probe's
    # E-field away from the DUT's (by cos^2 80 deg, -15 dB, at the ring's phi 80 / 100 deg),
    # the sum of both readings stays put.
    pole = [i for (i, p), r in by_key.items() if p == "theta" and r.theta_deg == 0.0]
    co_db = [by_key[(i, "theta")].power_dbm for i in pole]
    total_db = [10 * math.log10(10 ** (by_key[(i, "theta")].power_dbm / 10)
                                + 10 ** (by_key[(i, "phi")].power_dbm / 10)) for i in pole]
    assert max(co_db) - min(co_db) > 12.0
    assert max(total_db) - min(total_db) < 1.0


def test_run_nc_holds_both_polarizations_equal_to_the_journal(whole):
    out = subprocess.run([sys.executable, "-c", PLAIN_XARRAY, str(whole / "run.nc")],
                         capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    plain = json.loads(out.stdout)
    assert plain["polarization"] == list(POLARIZATIONS)
    by_key = _by_key(read_journal(whole / JOURNAL_NAME).records)
    for pol in POLARIZATIONS:
        assert plain["power"][pol] == {str(i): r.power_dbm for (i, p), r in by_key.items()
                                       if p == pol and r.valid}
    for i in range(POINTS):
        linear = 10 ** (by_key[(i, "theta")].power_dbm / 10) + \
            10 ** (by_key[(i, "phi")].power_dbm / 10)
        assert plain["total"][str(i)] == pytest.approx(10 * math.log10(linear), abs=1e-9)
    # The reference is per polarization too: on boresight, co minus cross is the declared 35 dB.
    pole = rt.open_run(whole).dataset.reference_dbm.sel(radius_m=0.08, theta_deg=0.0, phi_deg=0.0)
    co_db, cross_db = (pole.sel(polarization=p).item() for p in POLARIZATIONS)
    assert co_db - cross_db == pytest.approx(35.0, abs=0.1)


def test_a_kill_between_a_points_two_readings_resumes_losing_and_doubling_nothing(whole,
                                                                                  tmp_path):
    run_dir = tmp_path / "killed"
    proc = subprocess.Popen([sys.executable, "-m", "raptar_twin", "run", SCENARIO, "--out",
                             str(run_dir), "--no-rrd"], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE)
    journal = run_dir / JOURNAL_NAME
    deadline = time.monotonic() + 600
    while time.monotonic() < deadline:
        lines = journal.read_bytes().count(b"\n") if journal.exists() else 0
        if lines >= KILL_AFTER and lines % 2 == 1:
            break
        assert proc.poll() is None, proc.stderr.read().decode()[-2000:]
        time.sleep(0.005)
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait()
    killed = read_journal(journal).records
    settled = _by_key(killed)
    half_done = [i for i in {i for i, _ in settled} if len({p for j, p in settled if j == i}) == 1]
    assert half_done, "the kill should fall between a point's two readings"
    assert len(settled) < 2 * POINTS
    resumed = run_cli("run", SCENARIO, "--resume", run_dir, "--no-rrd")
    assert resumed.returncode == 0, resumed.stderr[-2000:]
    records = read_journal(journal).records
    keys = [r.scan_key for r in records if r.status in TERMINAL_STATUSES]
    assert sorted(keys) == sorted((i, p) for i in range(POINTS) for p in POLARIZATIONS)
    # The resumed run measured what the uninterrupted one did, reading for reading.
    uninterrupted = read_journal(whole / JOURNAL_NAME).records
    assert [r.deterministic_dict() for r in records] == \
        [r.deterministic_dict() for r in uninterrupted]


UNREACHABLE_ROLL = """\
name = "unreachable_roll"
description = "one 45 deg ring at 30 cm: at phi 45 deg the rolled probe is out of reach"

[grid]
order = "rows"
polarizations = ["theta", "phi"]

[[grid.shells]]
radius_m = 0.3
dphi_deg = 45
theta_deg = [45]

[rig]
riser = false
"""


def test_an_unreachable_roll_is_journaled_with_its_reason(tmp_path):
    path = tmp_path / "unreachable_roll.toml"
    path.write_text(UNREACHABLE_ROLL)
    run = rt.run_campaign(rt.load_scenario(path), out=tmp_path / "run", rrd=False,
                          progress=False)
    by_key = _by_key(run.records)
    assert len(by_key) == 16  # every measurement settled once
    rolled, unrolled = by_key[(1, "phi")], by_key[(1, "theta")]
    assert (rolled.phi_deg, rolled.theta_deg) == (45.0, 45.0)
    assert unrolled.status == "measured"  # the same point, probe not rolled, is in reach
    assert rolled.status == "unreachable" and rolled.power_dbm is None
    assert rolled.reason.startswith("phi polarization (probe rolled 90 deg): ")
    completeness = run.completeness
    assert completeness.accounted and not completeness.complete
    assert "1/phi" in completeness.unreachable
    status = run.dataset.status.sel(radius_m=0.3, theta_deg=45.0, phi_deg=45.0)
    assert [STATUSES[int(status.sel(polarization=p))] for p in POLARIZATIONS] == \
        ["measured", "unreachable"]
