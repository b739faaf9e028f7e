"""Monte-Carlo budget on Dask: real twin campaigns on a 2-worker LocalCluster, same table for the
same seed whatever the worker count, outputs written, impairments cost accuracy."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from raptar_twin.scenario.impairments import SEMI_ANECHOIC_LAB, apply_profile
from raptar_twin.scenario.loader import load_scenario
from raptar_twin.studies.sweep import (
    ALL,
    IDEAL,
    SweepOptions,
    run_sweep,
    sample_seeds,
    sweep_configs,
    sweep_tasks,
)

from ..cli_helpers import run_cli
from ..conftest import scenario_path

pytestmark = pytest.mark.slow  # whole campaigns; `-m 'not slow'` is the fast set

SAMPLES = 2
SEED = 11
GROUPS = ("bracket", "receiver_noise", "installation")
# A reduced 8 cm grid (12 points) keeps one campaign at ~1-2 s on the twin.
REDUCED_GRID = {"order": "serpentine",
                "shells": [{"radius_m": 0.08, "dphi_deg": 90.0, "theta_deg": [0.0, 20.0, 40.0]}]}
IDEAL_MAE_DB_MAX = 0.01  # the impairment-free twin only keeps the arm's settling error


@pytest.fixture(scope="module")
def reduced_scenario(tmp_path_factory) -> Path:
    import tomllib

    from raptar_twin.scenario.impairments import dump_toml

    data = tomllib.loads(scenario_path("table4_8cm_20deg").read_text())
    data["name"] = "sweep_ci_8cm"
    data["grid"] = REDUCED_GRID
    path = tmp_path_factory.mktemp("scenario") / "sweep_ci_8cm.toml"
    path.write_text(dump_toml(data))
    return path


@pytest.fixture(scope="module")
def one_worker_cli(reduced_scenario, tmp_path_factory) -> dict:
    out = tmp_path_factory.mktemp("sweep1")
    result = run_cli("sweep", reduced_scenario, "--samples", SAMPLES, "--seed", SEED,
                     "--impairments", ",".join(GROUPS), "--workers", 1, "--out", out, "--json")
    assert result.returncode == 0, result.stderr[-3000:]
    summary = json.loads(result.stdout.strip().splitlines()[-1])
    return {"summary": summary, "out": out}


def test_seeds_are_a_pure_function_of_seed_config_and_sample():
    assert sample_seeds(1, "bracket", 0) == sample_seeds(1, "bracket", 0)
    seeds = {sample_seeds(1, c, i) for c in ("none", "bracket") for i in range(3)}
    assert len(seeds) == 6
    labels = [label for label, _ in sweep_configs(SEMI_ANECHOIC_LAB)]
    assert labels[0] == IDEAL and labels[-1] == ALL and set(SEMI_ANECHOIC_LAB.groups) <= set(labels)


def test_sweep_tasks_redraw_the_bracket_per_sample():
    base = load_scenario(scenario_path("table4_8cm_20deg"))
    tasks = sweep_tasks(base, SEMI_ANECHOIC_LAB, 2, seed=3, groups=["bracket"])
    assert [t.key[1] for t in tasks] == [IDEAL, IDEAL, "bracket", "bracket", ALL, ALL]
    assert len({t.day for t in tasks}) == len(tasks)
    assert "bracket_error_per_day = true" in tasks[2].scenario_text
    ideal = apply_profile(base, SEMI_ANECHOIC_LAB, [])
    assert ideal.placement.bracket_tolerance_m == 0.0


def test_two_worker_local_cluster_gives_the_same_table_as_one_worker(reduced_scenario,
                                                                      one_worker_cli, tmp_path):
    scenario = load_scenario(reduced_scenario)
    two = run_sweep(scenario, SweepOptions(samples=SAMPLES, seed=SEED, groups=tuple(GROUPS),
                                           workers=2), out_dir=tmp_path / "sweep2")
    one = json.loads((one_worker_cli["out"] / "sweep.json").read_text())
    assert [r.__dict__ for r in two.rows] == one["rows"]  # exactly, not approximately
    assert one_worker_cli["summary"]["rows"] == one["rows"]
    rows = {r.impairment: r for r in two.rows}
    assert list(rows) == [IDEAL, *GROUPS, ALL]
    assert all(r.samples == SAMPLES for r in two.rows)
    assert rows[IDEAL].mae_db_mean < IDEAL_MAE_DB_MAX
    for g in GROUPS:
        assert rows[g].delta_mae_db > 0.0, g  # every impairment costs accuracy
    assert rows[ALL].mae_db_mean > max(rows[g].mae_db_mean for g in GROUPS)
    # The bracket is a different as-built lab in every sample: its MAE varies between samples.
    assert rows["bracket"].mae_db_std > 0.0
    for name in ("sweep.json", "sweep.md", "sweep.png"):
        f = tmp_path / "sweep2" / name
        assert f.is_file() and f.stat().st_size > 0
    assert (tmp_path / "sweep2" / "sweep.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    md = (tmp_path / "sweep2" / "sweep.md").read_text()
    assert all(f"| {g} |" in md for g in GROUPS)


def test_sweep_cli_rejects_bad_input_in_one_line(reduced_scenario):
    for args, field in ((("--samples", 0), "samples: must be >= 1"),
                        (("--samples", 1, "--impairments", "bogus"), "impairments: unknown"),
                        (("--samples", 1, "--profile", "bogus"), "--profile: unknown profile")):
        result = run_cli("sweep", reduced_scenario, *args)
        assert result.returncode == 2
        assert field in result.stderr and "Traceback" not in result.stderr


def test_a_run_without_plots_has_the_same_results_and_no_report(reduced_scenario, tmp_path):
    """Sweep tasks run in a temporary directory skip the report nobody reads: the summary, the
    metrics and run.nc are those of the plotted run."""
    import raptar_twin as rt

    scenario = load_scenario(reduced_scenario)
    plotted = rt.run_campaign(scenario, out=tmp_path / "plotted", seed=3, rrd=False,
                              progress=False)
    bare = rt.run_campaign(scenario, out=tmp_path / "bare", seed=3, rrd=False, progress=False,
                           plots=False)
    assert (plotted.run_dir / "report.md").is_file() and (plotted.run_dir / "plots").is_dir()
    assert not (bare.run_dir / "report.md").exists() and not (bare.run_dir / "plots").exists()
    assert (bare.run_dir / "run.nc").is_file()
    assert [r.deterministic_dict() for r in bare.records] == \
        [r.deterministic_dict() for r in plotted.records]
    keep = ("mae_db", "rmse_db", "pearson", "coverage", "measured")
    assert {k: bare.summary[k] for k in keep} == {k: plotted.summary[k] for k in keep}
    metrics = [json.loads((r.run_dir / "metrics.json").read_text()) for r in (plotted, bare)]
    assert metrics[0]["mae_db"] == metrics[1]["mae_db"]
    # A sweep that keeps its run directories keeps their reports (run_campaign_task).
    from raptar_twin.studies.dask_runner import CampaignTask, run_campaign_task

    kept = tmp_path / "kept"
    out = run_campaign_task(CampaignTask(("x",), scenario.text, scenario.source, 3, 0,
                                         str(kept)))
    assert out["error"] is None and (kept / "report.md").is_file()
    assert out["mae_db"] == bare.summary["mae_db"]
