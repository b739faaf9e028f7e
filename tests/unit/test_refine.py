"""Adaptive angular refinement: the lattice it may add, the leave-one-out error it ranks cells
by, the journal check of added points, and (small budget, twin RF model, no robot) that a
refined scan interpolates a DUT with a narrow null better than uniform grids of as many points."""

from __future__ import annotations

import numpy as np
import pytest

from raptar_twin.campaign.journal import read_journal
from raptar_twin.campaign.refine import (
    embed,
    expected_indices,
    interpolate_db,
    interpolation_error_db,
    loo_errors_db,
    next_refinement,
    refine_offline,
)
from raptar_twin.cell.scene import nominal_scene
from raptar_twin.errors import ScenarioError
from raptar_twin.records import PointRecord
from raptar_twin.rf import build_rf_model
from raptar_twin.rf.config import RfConfig
from raptar_twin.rf.pattern_io import write_pattern_csv
from raptar_twin.rf.patterns import DutPattern, with_null
from raptar_twin.rf.reference import free_space_reference
from raptar_twin.scenario.grid import (
    nominal_probe_poses,
    refinement_lattice,
    scan_points,
)
from raptar_twin.scenario.spec import parse_scenario

NULL = (32.0, 50.0, 30.0, 5.0)  # theta, phi (deg), depth (dB), width (deg): between 20 deg lines


def scenario(dphi, thetas, refine="", pattern="null.csv", source="<memory>"):
    return parse_scenario(f"""name = "n"
[grid]
[[grid.shells]]
radius_m = 0.08
dphi_deg = {dphi}
theta_deg = {list(thetas)}
{refine}
[rf]
dut_pattern_file = "{pattern}"
""", source)


def test_lattice_bisects_cells_and_never_repeats_a_grid_point_or_the_pole():
    s = scenario(20, [0, 20, 40, 60], "[grid.refine]\nbudget_points = 5\ntarget_db = 0.1\n")
    lattice = refinement_lattice(s.grid)
    base = {(p.phi_deg, p.theta_deg) for p in scan_points(s.grid)}
    keys = {(c.phi_deg, c.theta_deg) for c in lattice}
    assert len(keys) == len(lattice) == 72 * 12 - 54  # 72 phi x 12 theta off the pole, minus base
    assert not keys & base and all(c.theta_deg > 0 for c in lattice)
    assert {c.level for c in lattice} == {1, 2}
    assert all(c.level == 1 for c in lattice if c.phi_deg % 10 == 0 and c.theta_deg % 10 == 0)
    assert refinement_lattice(scenario(20, [0, 20]).grid) == ()


def test_leave_one_out_error_is_the_refit_without_the_point():
    rng = np.random.default_rng(4)
    xy = rng.uniform(-1, 1, (25, 2))
    values = np.sin(3 * xy[:, 0]) + xy[:, 1] ** 2 + rng.normal(0, 0.1, 25)
    fast = loo_errors_db(xy, values)
    for i in (0, 7, 24):
        rest = np.delete(np.arange(25), i)
        refit = interpolate_db(xy[rest], values[rest], xy[i:i + 1])[0]
        assert fast[i] == pytest.approx(values[i] - refit, abs=1e-8)
    # The interpolant reproduces its samples.
    assert interpolate_db(xy, values, xy) == pytest.approx(values, abs=1e-8)


def _measure(s):
    model = build_rf_model(s.rf, base_dir=s.base_dir)
    dut = nominal_scene(s.rig).dut_pose()
    return lambda points: free_space_reference(model, points, dut, nominal_probe_poses(s, points))


def test_refined_scan_beats_uniform_grids_of_as_many_points_on_a_narrow_null(tmp_path):
    theta, phi, depth, width = NULL
    write_pattern_csv(tmp_path / "null.csv",
                      with_null(DutPattern.from_config(RfConfig()), theta, phi, depth, width))
    source = str(tmp_path / "n.toml")
    base = 72
    refined_s = scenario(20, [0, 20, 40, 60], "[grid.refine]\nbudget_points = 22\n"
                         "target_db = 0.05\n", source=source)
    points, values = refine_offline(refined_s.grid, _measure(refined_s))
    assert len(points) == base + 22 <= round(1.3 * base)
    assert [p.index for p in points] == list(range(len(points)))
    dense = scenario(2.5, [float(t) for t in np.arange(0, 60.01, 2.5)], source=source)
    truth = scan_points(dense.grid)
    truth_db = _measure(dense)(truth)
    rms_refined, _ = interpolation_error_db(points, values, truth, truth_db, 10.0)
    # The cells around the null got points (within one base cell of it).
    near = [p for p in points[base:] if abs(p.theta_deg - theta) <= 20 and abs(p.phi_deg - phi) <= 20]
    assert len(near) >= 5
    for dphi, thetas in ((15, [0, 20, 40, 60]), (20, [0, 15, 30, 45, 60])):  # 96 and 90 points
        uniform_s = scenario(dphi, thetas, source=source)
        uniform = scan_points(uniform_s.grid)
        assert abs(len(uniform) - len(points)) <= 4
        rms_uniform, _ = interpolation_error_db(uniform, _measure(uniform_s)(uniform), truth,
                                                truth_db, 10.0)
        assert rms_refined < rms_uniform, (dphi, thetas, rms_refined, rms_uniform)


def _record(index, phi, theta, status="measured", power=-40.0):
    return PointRecord(index=index, phi_deg=phi, theta_deg=theta, radius_m=0.08, status=status,
                       power_dbm=power if status == "measured" else None,
                       valid=status == "measured", lab_time_s=float(index), wall_time_utc="",
                       reason=None if status == "measured" else "test")


def _journal(tmp_path, records):
    path = tmp_path / "journal.jsonl"
    path.write_text("".join(r.to_json() + "\n" for r in records))
    return path


def test_journal_reader_accepts_added_points_on_the_lattice_only(tmp_path):
    s = scenario(90, [0, 45, 90], "[grid.refine]\nbudget_points = 2\ntarget_db = 0.01\n")
    grid = [_record(p.index, p.phi_deg, p.theta_deg, power=-40.0 - p.index)
            for p in scan_points(s.grid)]
    n = len(grid)
    ok = [*grid, _record(n, 45.0, 67.5), _record(n + 1, 135.0, 22.5)]
    assert len(read_journal(_journal(tmp_path, ok), grid=s.grid).records) == n + 2
    bad = {
        "not on the grid's refinement lattice": [*grid, _record(n, 44.0, 67.5)],
        "a base grid point": [*grid, _record(n, 90.0, 45.0)],
        "next added point": [*grid, _record(n + 1, 45.0, 67.5)],
        "same coordinates": [*grid, _record(n, 45.0, 67.5), _record(n + 1, 45.0, 67.5)],
        "refine budget": [*ok, _record(n + 2, 225.0, 22.5)],
    }
    for problem, records in bad.items():
        with pytest.raises(ScenarioError, match=problem):
            read_journal(_journal(tmp_path, records), grid=s.grid)
    # Without [grid.refine] an index past the grid is refused as before.
    with pytest.raises(ScenarioError, match="index"):
        read_journal(_journal(tmp_path, ok), grid=scenario(90, [0, 45, 90]).grid)


def test_next_point_is_a_function_of_the_journal_and_completeness_waits_for_it():
    s = scenario(30, [0, 30, 60], "[grid.refine]\nbudget_points = 3\ntarget_db = 0.01\n")
    points = scan_points(s.grid)
    xy = embed([p.theta_deg for p in points], [p.phi_deg for p in points], 15.0)
    records = [_record(p.index, p.phi_deg, p.theta_deg, power=float(-40 + 5 * np.cos(4 * x)))
               for p, (x, _) in zip(points, xy)]
    first = next_refinement(s.grid, records)
    assert first is not None and first.index == len(points)
    assert next_refinement(s.grid, list(records)) == first  # deterministic
    assert expected_indices(s.grid, records)[-1] == first.index  # missing until measured
    # A fault record for it: the same point is tried again, not a new one chosen.
    faulted = [*records, _record(first.index, first.phi_deg, first.theta_deg, status="fault")]
    assert next_refinement(s.grid, faulted) == first
    done = [*records, _record(first.index, first.phi_deg, first.theta_deg)]
    second = next_refinement(s.grid, done)
    assert second is not None and second.index == first.index + 1 and second != first
    full = [*done, _record(second.index, second.phi_deg, second.theta_deg),
            _record(second.index + 1, 15.0, 45.0)]
    assert next_refinement(s.grid, full) is None  # budget spent
    assert expected_indices(s.grid, full) == list(range(len(points) + 3))
