"""The adaptive dwell in whole campaigns on the twin (driver over TCP to the virtual PXA), and the
dwell study through the CLI on a tiny grid: settings, seeds, outputs, lab time and accuracy."""

from __future__ import annotations

import json

import pytest

import raptar_twin as rt
from raptar_twin.scenario.spec import parse_scenario
from raptar_twin.studies.dwell import ADAPTIVE, dwell_variant, setting_label

from ..cli_helpers import run_cli

pytestmark = pytest.mark.slow  # whole campaigns; `-m 'not slow'` is the fast set

# 8 points at 8 cm: a campaign is a few seconds on the twin.
TINY = """name = "dwell_ci_8cm"
description = "dwell study on a tiny grid"

[grid]
[[grid.shells]]
radius_m = 0.08
dphi_deg = 90
theta_deg = [20, 40]
"""
ADAPTIVE_TABLE = """
[acquisition]
dwell = "adaptive"
dwell_min_s = 1.0
dwell_max_s = 6.0
"""
POINTS = 8


@pytest.fixture(scope="module")
def tiny_path(tmp_path_factory):
    path = tmp_path_factory.mktemp("dwell") / "dwell_ci_8cm.toml"
    path.write_text(TINY)
    return path


def test_an_adaptive_campaign_journals_the_dwell_it_used(tmp_path):
    scenario = parse_scenario(TINY + ADAPTIVE_TABLE, str(tmp_path / "a.toml"))
    run = rt.run_campaign(scenario, out=tmp_path / "run", seed=3, rrd=False, progress=False)
    assert run.completeness.complete and len(run.records) == POINTS
    for r in run.records:
        assert 1.0 <= r.dwell_s <= 6.0
        assert len(r.dwell_increments_db) == 3
        if r.dwell_s < 6.0:  # stopped early: converged
            assert all(d < 0.05 for d in r.dwell_increments_db)
    again = rt.open_run(run.run_dir)  # the reader validates the new member and its checksum
    assert again.records == run.records
    fixed = rt.run_campaign(dwell_variant(scenario, 20.0), out=tmp_path / "fixed", seed=3,
                            rrd=False, progress=False)
    assert all(r.dwell_s == 20.0 and r.dwell_increments_db is None for r in fixed.records)
    assert "dwell_increments_db" not in (run.run_dir.parent / "fixed" / "journal.jsonl").read_text()
    assert run.lab_s < fixed.lab_s - POINTS * (20.0 - 6.0)


def test_dwell_study_through_the_cli(tiny_path, tmp_path):
    out = tmp_path / "study"
    result = run_cli("dwell-study", tiny_path, "--dwells", "1,5", "--seeds", 2, "--seed", 7,
                     "--workers", 2, "--out", out, "--json", timeout_s=600)
    assert result.returncode == 0, result.stderr[-3000:]
    summary = json.loads(result.stdout.strip().splitlines()[-1])
    rows = {r["setting"]: r for r in summary["rows"]}
    assert list(rows) == [setting_label(1.0), setting_label(5.0), ADAPTIVE]
    assert all(r["runs"] == 2 and r["failed"] == 0 for r in rows.values())
    assert rows["fixed 1 s"]["dwell_used_s_mean"] == 1.0
    assert rows["fixed 5 s"]["dwell_used_s_max"] == 5.0
    # every dwell second is lab time: 8 points x 4 s between the fixed settings
    assert rows["fixed 5 s"]["lab_s_mean"] - rows["fixed 1 s"]["lab_s_mean"] == \
        pytest.approx(POINTS * 4.0, abs=1.0)
    assert rows[ADAPTIVE]["lab_s_mean"] < rows["fixed 5 s"]["lab_s_mean"]
    maes = [r["mae_db_mean"] for r in rows.values()]
    assert all(m > 0 for m in maes) and max(maes) - min(maes) < 0.5  # dwell: hold bias only
    assert all(0 <= r["repeat_mae_db_mean"] < 1.0 for r in rows.values())
    for name in ("dwell_study.json", "dwell_study.md", "dwell_study.png"):
        assert (out / name).stat().st_size > 0
    assert "| adaptive |" in (out / "dwell_study.md").read_text()
    assert len(list((out / "runs").iterdir())) == 6  # the runs stay for inspection


def test_dwell_study_refuses_a_single_seed(tiny_path, tmp_path):
    result = run_cli("dwell-study", tiny_path, "--seeds", 1, "--out", tmp_path / "x")
    assert result.returncode == 2 and "seeds" in result.stderr and "Traceback" not in result.stderr
