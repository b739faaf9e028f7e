"""Replay and calibration on twin runs with a known (hidden) as-built cell.

The cell is a 37-point 8 cm grid under ``semi_anechoic_lab`` whose as-built errors are stated as
known values (``[placement] bracket_error_m`` ...), drawn per seed; the day draws the
calibration does not model (DUT tilt, horn roll) are switched off, so its residuals are noise.
"""

from __future__ import annotations

import json
import math
from dataclasses import replace

import numpy as np
import pytest
import tomli_w

import raptar_twin as rt
from raptar_twin.backends.protocols import ScanObserverBase
from raptar_twin.campaign.journal import Journal
from raptar_twin.errors import RobotFault
from raptar_twin.geometry import euler_zyx_matrix, make_transform
from raptar_twin.records import PointRecord
from raptar_twin.scenario.as_built import (
    GROUP_INDEX,
    PARAMETER_GROUPS,
    profile_document,
    rig_fingerprint,
)
from raptar_twin.run_layout import RunLayout
from raptar_twin.scenario.health_spec import HealthSpec
from raptar_twin.scenario.impairments import SEMI_ANECHOIC_LAB, apply_profile
from raptar_twin.studies.calibrate import DEFAULT_GROUPS

from ..cli_helpers import run_cli

REPLAY_CSV, REPLAY_JSON, REPLAY_PLOT = RunLayout.REPLAY_CSV, RunLayout.REPLAY_JSON, RunLayout.REPLAY_PLOT

CELL = """name = "calib_8cm"
description = "8 cm, 30 deg phi steps, theta to 60 deg (37 points)"

[grid]
order = "serpentine"

[[grid.shells]]
radius_m = 0.08
dphi_deg = 30
theta_deg = [0, 20, 40, 60]

[rig]
riser = false
"""
TINY = CELL.replace('name = "calib_8cm"', 'name = "tiny"').replace(
    "dphi_deg = 30\ntheta_deg = [0, 20, 40, 60]", "dphi_deg = 90\ntheta_deg = [0, 30]")
UNMODELLED_OFF = {"dut_position_tolerance_m": 0.0, "dut_angle_tolerance_deg": 0.0,
                  "probe_roll_tolerance_deg": 0.0}
TOLERANCE = {"mm": 0.3, "deg": 0.15, "dB": 0.1}


def hidden_as_built(seed: int) -> rt.AsBuilt:
    """Bracket 1.5 mm and 0.8 deg, DUT 1 mm in x/y, each in a direction drawn from ``seed``;
    chain level -1.2 dB."""
    rng = np.random.default_rng([seed, 17])

    def unit(n: int) -> np.ndarray:
        v = rng.normal(size=n)
        return v / np.linalg.norm(v)

    return rt.AsBuilt(-1.2, tuple((1.5 * unit(3)).tolist()), tuple((0.8 * unit(3)).tolist()),
                      (*(1.0 * unit(2)).tolist(), 0.0))


def cell_scenario(tmp_path, truth: rt.AsBuilt, text: str = CELL):
    path = tmp_path / "cell.toml"
    path.write_text(text)
    placement = {"bracket_error_m": [x * 1e-3 for x in truth.bracket_translation_mm],
                 "bracket_error_deg": list(truth.bracket_rotation_deg),
                 "dut_offset_m": [x * 1e-3 for x in truth.dut_offset_mm], **UNMODELLED_OFF}
    return apply_profile(rt.load_scenario(path), SEMI_ANECHOIC_LAB,
                         extra={"placement": placement,
                                "rf": {"chain_level_error_db": truth.chain_level_db}})


def _run(scenario, out, seed=0, **kw):
    return rt.run_campaign(scenario, out=out, seed=seed, rrd=False, progress=False, **kw)


def snapshot(run_dir) -> dict:
    return {p.relative_to(run_dir): p.read_bytes() for p in sorted(run_dir.rglob("*"))
            if p.is_file()}


# Seed 5 draws the bracket's z at +1.34 mm, beyond a quarter wavelength (1.24 mm) from the
# nominal: the probe-DUT distance is seen through the horn-board standing wave, branches at
# -1.11, -0.26 and +1.37 mm fit within a chi-square of 2, and calibrate (warning of the
# ambiguity) keeps the one nearest the nominal, with a standard error that spans the branches.
HALF_WAVELENGTH_MM = 2.5  # at 60 GHz: the standing wave's period in the probe-DUT distance


@pytest.mark.slow
@pytest.mark.parametrize("seed", [3, pytest.param(4, marks=pytest.mark.extended),
                                  pytest.param(5, marks=pytest.mark.extended)])
def test_calibration_recovers_a_hidden_as_built_error(tmp_path, seed):
    truth = hidden_as_built(seed)
    run = _run(cell_scenario(tmp_path, truth), tmp_path / "run", seed=seed)
    result = rt.calibrate_runs([run.run_dir], out=tmp_path / "profile.toml")
    vector = truth.vector()
    expected = {name: vector[i] for g in DEFAULT_GROUPS
                for name, i in zip(PARAMETER_GROUPS[g][0], GROUP_INDEX[g])}
    assert len(expected) == 9
    assert {e.name for e in result.estimates} == set(expected)
    ambiguous = any(w.startswith("bracket_z_mm is ambiguous") for w in result.warnings)
    beyond_two_sigma = []
    for e in result.estimates:
        assert e.identified, (e.name, result.warnings)
        # honest, finite uncertainty; branches of the probe-DUT distance widen bracket z's
        bound = HALF_WAVELENGTH_MM if ambiguous and e.name == "bracket_z_mm" else 1.0
        assert 0.0 < e.std_error < bound, (e, result.warnings)
        miss = abs(e.value - expected[e.name])
        # Honest standard errors put 4.6 % of estimates beyond two of them: of nine, one may
        # be (still within three); two are a failure of the fit or of its uncertainty.
        assert miss <= max(TOLERANCE[e.unit], 3.0 * e.std_error), (e, expected[e.name])
        if miss > max(TOLERANCE[e.unit], 2.0 * e.std_error):
            beyond_two_sigma.append(e.name)
    assert len(beyond_two_sigma) <= 1, beyond_two_sigma
    assert result.rms_after_db < 0.5 * result.rms_before_db
    assert 0.5 < result.chi2_per_dof < 2.0  # residuals are what the noise model says
    # The profile makes the twin's cell the calibrated one.
    profile = rt.load_profile_file(result.profile_path)
    assert profile.rig_fingerprint == rig_fingerprint(run.scenario)
    assert profile.as_built.chain_level_db == pytest.approx(result.as_built.chain_level_db)


class MoveDut(ScanObserverBase):
    """Knocks the twin's DUT out of place for some points (and puts it back after them)."""

    def __init__(self, world, indices, shift_m, tilt_deg) -> None:
        self.world, self.indices = world, set(indices)
        self.home = world.T_world_dut.copy()
        R = euler_zyx_matrix(0.0, math.radians(tilt_deg), 0.0)  # tipped over about y
        self.moved = make_transform(None, shift_m) @ self.home @ make_transform(R)

    def on_point_start(self, point) -> None:
        self.world.T_world_dut = (self.moved if point.index in self.indices else self.home).copy()


@pytest.mark.slow
def test_replay_flags_exactly_the_points_where_the_dut_was_moved(tmp_path):
    truth = hidden_as_built(7)
    # The scan's own plausibility check retakes, then journals invalid, a reading of a DUT
    # tipped this far below its prediction: off, so every reading reaches the replay tested here.
    scenario = replace(cell_scenario(tmp_path, truth), health=HealthSpec(enabled=False))
    disturbed = {26, 27, 28, 29}  # theta 40 deg, phi 60-150 deg
    with rt.build_bench(scenario, seed=7) as bench:
        mover = MoveDut(bench.robot.world, disturbed, (0.0, 0.003, 0.0), 20.0)
        run = _run(scenario, tmp_path / "run", seed=7, bench=bench, observers=[mover])
    result = rt.replay_run(run.run_dir)
    assert set(result.flagged) == disturbed
    z = {p.index: abs(p.z_score) for p in result.points}
    assert max(v for i, v in z.items() if i not in disturbed) < 3.0
    assert min(z[i] for i in disturbed) > 3.0
    # the scenario states the as-built cell: at the undisturbed points only noise is left (the
    # DUT drift, 0.1 dB 1 sigma, is a common offset over a scan)
    calm = [p.residual_db for p in result.points if p.index not in disturbed]
    assert abs(np.mean(calm)) < 0.25 and np.std(calm) < 0.2
    assert result.summary()["as_built_from"] == "scenario"
    # executed vs planned pose: the stated bracket error, seen through the kinematics
    assert all(1.0 < p.position_deviation_mm < 2.0 for p in result.points)
    # outputs: table, JSON, figure, report section, dataset variables
    rows = (run.run_dir / REPLAY_CSV).read_text().splitlines()
    assert len(rows) == 1 + len(result.points)
    saved = json.loads((run.run_dir / REPLAY_JSON).read_text())
    assert saved["flagged"] == sorted(disturbed)
    assert (run.run_dir / REPLAY_PLOT).stat().st_size > 10_000
    report = (run.run_dir / "report.md").read_text()
    assert report.count("## Replay") == 1 and "26, 27, 28, 29" in report
    rt.replay_run(run.run_dir)  # again: the section is replaced, not repeated
    assert (run.run_dir / "report.md").read_text().count("## Replay") == 1
    ds = rt.open_run(run.run_dir).dataset
    flagged = ds["replay_flagged"].values
    assert int(np.nansum(flagged)) == len(disturbed)
    assert ds["replay_residual_db"].attrs["units"] == "dB"


@pytest.fixture(scope="module")
def small_runs(tmp_path_factory):
    """A finished tiny run, a tiny run of another rig (DUT on the riser), an incomplete run
    (lost link) and a run journaled without joints."""
    root = tmp_path_factory.mktemp("small")
    truth = hidden_as_built(0)
    done = _run(cell_scenario(root, truth, TINY), root / "done").run_dir
    riser = _run(cell_scenario(root, truth, TINY.replace("riser = false", "riser = true")),
                 root / "riser").run_dir
    lossy = cell_scenario(root, truth, TINY + "\n[faults]\nlost_link_at = [2]\n")
    with pytest.raises(RobotFault):
        _run(lossy, root / "incomplete")
    scenario = rt.load_scenario(done / "scenario.toml")
    with Journal.create(root / "nojoints", scenario.text, scenario.hash, {"seed": 0}) as j:
        for r in rt.open_run(done).records:
            j.append(PointRecord(**{**r.to_dict(), "q_rad": None}))
    return {"done": done, "riser": riser, "incomplete": root / "incomplete",
            "nojoints": root / "nojoints"}


def _refused(args, runs, field_text) -> None:
    before = {d: snapshot(d) for d in runs}
    result = run_cli(*args)
    assert result.returncode == 2, result.stderr
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: "), result.stderr
    assert field_text in lines[0]
    assert "Traceback" not in result.stderr
    assert {d: snapshot(d) for d in runs} == before  # nothing written


@pytest.mark.slow
@pytest.mark.parametrize("command", ["replay", "calibrate"])
def test_bad_runs_are_refused_in_one_line(small_runs, command, tmp_path):
    _refused([command, small_runs["nojoints"]], [small_runs["nojoints"]], "q_rad: ")
    _refused([command, small_runs["incomplete"]], [small_runs["incomplete"]], "incomplete run")
    if command == "calibrate":
        _refused(["calibrate", small_runs["done"], small_runs["riser"], "--out",
                  tmp_path / "p.toml"], [small_runs["done"], small_runs["riser"]],
                 "a different rig")
        assert not (tmp_path / "p.toml").exists()
        _refused(["calibrate", small_runs["done"], "--params", "chain_level,bracket_tilt"],
                 [small_runs["done"]], "unknown parameter group 'bracket_tilt'")
    else:
        other = tmp_path / "other_rig.toml"
        riser = rt.load_scenario(small_runs["riser"] / "scenario.toml")
        other.write_bytes(tomli_w.dumps(profile_document(
            rt.AsBuilt(-1.0), ["chain_level"], rig_fingerprint(riser), uncertainty={},
            calibrated_from=[str(small_runs["riser"])], created_utc="x")).encode())
        _refused(["replay", small_runs["done"], "--profile", other], [small_runs["done"]],
                 "calibrated on a different rig")
        _refused(["run", small_runs["done"] / "scenario.toml", "--profile", other, "--out",
                  tmp_path / "never"], [small_runs["done"]], "calibrated on a different rig")
        assert not (tmp_path / "never").exists()


@pytest.mark.slow
def test_report_reference_at_executed_poses(small_runs, tmp_path):
    import shutil

    from raptar_twin.cell.scene import nominal_scene
    from raptar_twin.rf import build_rf_model

    run_dir = tmp_path / "run"
    shutil.copytree(small_runs["done"], run_dir)
    commanded = (run_dir / "reference.csv").read_text()
    result = run_cli("report", run_dir, "--reference-at", "executed")
    assert result.returncode == 0, result.stderr
    metrics = json.loads((run_dir / "metrics.json").read_text())
    assert metrics["reference"]["reference_at"] == "executed"
    executed = (run_dir / "reference.csv").read_text()
    assert executed != commanded
    run = rt.open_run(run_dir)
    scene = nominal_scene(run.scenario.rig)
    model = build_rf_model(run.scenario.rf, base_dir=run.scenario.base_dir)
    r = next(r for r in run.records if r.index == 3)
    expected = model.free_space_power_dbm(scene.fk(np.asarray(r.q_rad))[1].copy(),
                                          scene.dut_pose())
    rows = [line.split(",") for line in executed.splitlines()[1:]]
    row = next(x for x in rows if (float(x[0]), float(x[1])) == (r.phi_deg, r.theta_deg))
    assert float(row[3]) == pytest.approx(expected, abs=1e-5)
    again = run_cli("report", run_dir)  # the default is the commanded poses, as before
    assert again.returncode == 0, again.stderr
    assert (run_dir / "reference.csv").read_text() == commanded


@pytest.mark.slow
def test_replay_calibrate_and_run_with_the_profile_through_the_cli(small_runs, tmp_path):
    import shutil

    run_dir = tmp_path / "run"
    shutil.copytree(small_runs["done"], run_dir)
    replay = run_cli("replay", run_dir, "--json")
    assert replay.returncode == 0, replay.stderr
    summary = json.loads(replay.stdout.strip().splitlines()[-1])
    assert summary["points"] == len(rt.open_run(run_dir).records)
    assert summary["as_built_from"] == "scenario" and summary["flag_sigma"] == 3.0
    profile = tmp_path / "p.toml"
    cal = run_cli("calibrate", run_dir, "--params", "chain_level", "--out", profile, "--json")
    assert cal.returncode == 0, cal.stderr
    fitted = json.loads(cal.stdout.strip().splitlines()[-1])
    (estimate,) = fitted["estimates"]
    assert estimate["name"] == "chain_level_db" and estimate["identified"]
    # The command prints the library's fit (the chain level alone also absorbs the unfitted
    # bracket error, so it is not the hidden -1.2 dB itself; the recovery test checks that).
    api = rt.calibrate_runs([run_dir], groups=["chain_level"], write=False)
    assert estimate["value"] == pytest.approx(api.estimate("chain_level_db").value, abs=1e-9)
    assert estimate["value"] < 0  # the hidden chain loss is a loss
    assert fitted["profile_path"] == str(profile)
    again = run_cli("run", run_dir / "scenario.toml", "--profile", profile, "--out",
                    tmp_path / "calibrated", "--no-rrd", "--json")
    assert again.returncode == 0, again.stderr
    scenario = rt.load_scenario(tmp_path / "calibrated" / "scenario.toml")
    assert scenario.rf.chain_level_error_db == pytest.approx(estimate["value"])
