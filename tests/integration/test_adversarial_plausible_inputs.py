"""Nothing wrong may look right: input that would pass as data is refused, or judged by the
rule made for it, through the command line as a user meets it. After every refusal every file
that existed (the run, the input files) is byte-identical.

The classes: a far-field reference that samples only part of the measured directions (only
the points inside its sampled region get a reference, the coverage rule judges the rest);
angles in radians under a CST [deg.] header; a calibrated profile without [as_built] or with a
value out of its range; a journal line whose numbers no scan writes, with a good checksum."""

from __future__ import annotations

import json
import shutil

import numpy as np
import pytest
import tomli_w

from raptar_twin.campaign.rundir import reference_powers
from raptar_twin.errors import ScenarioError
from raptar_twin.records import RECORD_RANGES, PointRecord
from raptar_twin.rf.config import RfConfig
from raptar_twin.rf.pattern_io import load_pattern, write_cst_farfield
from raptar_twin.rf.patterns import DutPattern, TablePattern, sample_pattern
from raptar_twin.scenario.as_built import (
    PROFILE_RANGES,
    AsBuilt,
    load_profile_file,
    profile_document,
    rig_fingerprint,
)
from raptar_twin.scenario.grid import scan_points
from raptar_twin.scenario.loader import load_scenario

from ..cli_helpers import run_cli
from ..conftest import scenario_path
from ..refusal_checks import assert_one_line, assert_untouched, tree_hashes

SCENARIO = "table4_8cm_20deg"  # theta 0/20/40/60 x phi 0..340 step 20: 72 points


@pytest.fixture
def run_copy(finished_8cm, tmp_path):
    copy = tmp_path / "run"
    shutil.copytree(finished_8cm, copy)
    return copy


@pytest.fixture(scope="module")
def full_pattern() -> TablePattern:
    """The scenario's own DUT pattern, tabulated over the whole sphere (1 x 5 deg)."""
    return sample_pattern(DutPattern.from_config(RfConfig()), 1.0, 5.0)


def _cut(pattern: TablePattern, theta_max_deg: float = 180.0,
         phi_max_deg: float = 360.0) -> TablePattern:
    t, p = pattern.theta_deg <= theta_max_deg, pattern.phi_deg <= phi_max_deg
    return TablePattern(pattern.theta_deg[t], pattern.phi_deg[p],
                        pattern.gain_dbi_grid[np.ix_(t, p)])


# --- a far-field reference over part of the measured directions ---------------------------------

def test_a_reference_over_theta_0_to_10_is_refused_for_a_run_at_larger_theta(
        run_copy, tmp_path, full_pattern):
    part = tmp_path / "part.txt"
    write_cst_farfield(part, _cut(full_pattern, theta_max_deg=10.0))
    before = tree_hashes(tmp_path)
    result = run_cli("report", run_copy, "--reference", part)
    # Only the 18 readings at theta 0 lie inside the sampled cone (the DUT frame is the scan
    # sphere's on this rig): 18 of 72.
    assert_one_line(result, f"{part}: rows: covers 18 of the run's 72 measured points",
                    "theta 0-10 deg", "min_reference_coverage")
    assert_untouched(before, tmp_path)


def test_a_partial_reference_is_compared_only_where_it_samples(run_copy, tmp_path, full_pattern):
    part, full = tmp_path / "part.txt", tmp_path / "full.txt"
    write_cst_farfield(part, _cut(full_pattern, theta_max_deg=45.0))
    write_cst_farfield(full, full_pattern)
    result = run_cli("report", run_copy, "--reference", part, "--min-reference-coverage", "0.75")
    assert result.returncode == 0, result.stderr
    assert "covers 54 of 72 measured points" in result.stdout  # theta 0, 20, 40: 3 x 18
    metrics = json.loads((run_copy / "metrics.json").read_text())
    assert (metrics["compared"], metrics["reference_missing"]) == (54, 18)
    # Inside its region the cut table is the full one: the same errors at the same points.
    records = {r["index"]: r for r in map(json.loads, (run_copy / "journal.jsonl")
                                          .read_text().splitlines())}
    scenario = load_scenario(scenario_path(SCENARIO))
    points = scan_points(scenario.grid)
    ref = reference_powers(scenario, points, dut_pattern=load_pattern(full))
    inside = [p.index for p in points if p.theta_deg <= 45.0]
    expected_mae = np.mean([abs(records[i]["power_dbm"] - ref[i]) for i in inside])
    assert metrics["mae_db"] == pytest.approx(expected_mae, abs=1e-9)


def test_a_reference_sampled_over_part_of_phi_covers_exactly_that_part(full_pattern):
    """Brute force over the grid: inside = the pole (sampled at every phi) or phi in [0, 90]."""
    scenario = load_scenario(scenario_path(SCENARIO))
    points = scan_points(scenario.grid)
    cut = _cut(full_pattern, theta_max_deg=90.0, phi_max_deg=90.0)
    assert not cut.full_phi
    got = set(reference_powers(scenario, points, dut_pattern=cut))
    want = {p.index for p in points if p.theta_deg == 0.0 or 0.0 <= p.phi_deg <= 90.0}
    assert got == want and len(want) == 18 + 3 * 5
    assert set(reference_powers(scenario, points, dut_pattern=full_pattern)) == \
        {p.index for p in points}


def test_sampled_edges_are_inclusive_and_a_step_beyond_is_outside(full_pattern):
    cut = _cut(full_pattern, theta_max_deg=30.0, phi_max_deg=90.0)
    theta = np.radians([30.0, 30.0 + 5e-4, 30.01, 10.0, 10.0, 10.0, 0.0])
    phi = np.radians([45.0, 45.0, 45.0, 90.0, 90.01, 359.99, 200.0])
    assert cut.sampled(theta, phi).tolist() == [True, True, False, True, False, False, True]


def test_radians_under_a_cst_degree_header_are_refused(run_copy, tmp_path, full_pattern):
    t, p, g = full_pattern.samples()
    lines = ["Theta [deg.]    Phi   [deg.]    Abs(Gain)[dBi   ]", "-" * 48]
    lines += [f"{a:16.6f}{b:16.6f}{c:24.6e}" for a, b, c in zip(np.radians(t), np.radians(p), g)]
    rad = tmp_path / "radians.txt"
    rad.write_text("\n".join(lines) + "\n")
    before = tree_hashes(tmp_path)
    assert_one_line(run_cli("report", run_copy, "--reference", rad),
                    f"{rad}: line 1: the angles look like radians")
    scenario = tmp_path / "s.toml"
    scenario.write_text(scenario_path(SCENARIO).read_text().replace(
        "[rig]", f'[rf]\ndut_pattern_file = "{rad}"\n\n[rig]'))
    before = tree_hashes(tmp_path)
    assert_one_line(run_cli("validate", scenario), "look like radians")
    assert_untouched(before, tmp_path)
    # The same table in degrees is a pattern like any other.
    write_cst_farfield(tmp_path / "degrees.txt", full_pattern)
    assert run_cli("report", run_copy, "--reference", tmp_path / "degrees.txt").returncode == 0


# --- calibrated profiles ------------------------------------------------------------------------

def _profile(tmp_path, as_built=None, groups=("chain_level",), edit=None):
    scenario = load_scenario(scenario_path(SCENARIO))
    doc = profile_document(as_built or AsBuilt(chain_level_db=-1.0), groups,
                           rig_fingerprint(scenario), uncertainty={"chain_level_db": 0.01},
                           calibrated_from=["runs/a"], created_utc="2026-01-01T00:00:00+00:00")
    if edit:
        edit(doc)
    path = tmp_path / "profile.toml"
    path.write_bytes(tomli_w.dumps(doc).encode("utf-8"))
    return path


@pytest.mark.parametrize("edit,field", [
    (lambda d: d.pop("as_built"), "as_built: missing"),
    (lambda d: d.update(as_built={}), "as_built.<table>: empty"),
    (lambda d: d["as_built"].update(chain_level_db=1e300), "as_built.chain_level_db: must be <="),
    (lambda d: d["as_built"].update(bracket_translation_mm=[0.0, 25.0, 0.0]),
     "as_built.bracket_translation_mm[1]"),
    (lambda d: d["uncertainty"].update(chain_level_db=-1.0), "uncertainty.chain_level_db"),
    (lambda d: d["profile"].update(calibrated_from="runs/a"), "profile.calibrated_from"),
    (lambda d: d.update(extra={"x": 1}), "extra: unknown field"),
])
def test_bad_profiles_are_refused_naming_the_profile_file(tmp_path, edit, field):
    profile = _profile(tmp_path, edit=edit)
    out = tmp_path / "run"
    before = tree_hashes(tmp_path)
    assert_one_line(run_cli("run", SCENARIO, "--profile", profile, "--out", out),
                    f"{profile}: {field}")
    assert not out.exists()
    assert_untouched(before, tmp_path)


def test_a_profile_the_scenario_cannot_take_names_the_profile_file(tmp_path):
    # Scale 2.6 keeps the value in its own range, but the scenario's 70 / 80 deg beamwidths
    # become 182 / 208 deg, beyond the (0, 180] deg a beamwidth may have.
    profile = _profile(tmp_path, AsBuilt(dut_pattern_scale=2.6), ("dut_pattern_scale",))
    before = tree_hashes(tmp_path)
    assert_one_line(run_cli("run", SCENARIO, "--profile", profile, "--out", tmp_path / "r"),
                    f"{profile}: as_built: makes scenario '{SCENARIO}' invalid", "dut_hpbw_e_deg")
    assert_untouched(before, tmp_path)


@pytest.mark.parametrize("key", sorted(PROFILE_RANGES))
def test_every_profile_value_is_held_to_its_range_at_both_ends(tmp_path, key):
    low, high = PROFILE_RANGES[key]
    group = {"chain_level_db": "chain_level", "bracket_translation_mm": "bracket_translation",
             "bracket_rotation_deg": "bracket_rotation", "dut_offset_mm": "dut_offset",
             "dut_pattern_scale": "dut_pattern_scale"}[key]
    for value, ok in ((low, True), (high, True), (low - abs(low) * 1e-6 - 1e-9, False),
                      (high + abs(high) * 1e-6, False)):
        item = value if key in ("chain_level_db", "dut_pattern_scale") else [0.0, value, 0.0]
        path = _profile(tmp_path, groups=(group,),
                        edit=lambda d: d.update(as_built={key: item}))
        if ok:
            assert load_profile_file(path).groups == (group,)
        else:
            with pytest.raises(ScenarioError) as err:
                load_profile_file(path)
            assert err.value.file == str(path) and err.value.field.startswith(f"as_built.{key}")


def test_a_scenario_chain_level_beyond_its_range_is_bad_input(tmp_path):
    path = tmp_path / "s.toml"
    path.write_text(scenario_path(SCENARIO).read_text().replace(
        "[rig]", "[rf]\nchain_level_error_db = 1e300\n\n[rig]"))
    before = tree_hashes(tmp_path)
    assert_one_line(run_cli("validate", path), f"{path}: rf: chain_level_error_db must be within")
    assert_untouched(before, tmp_path)


# --- journal numbers no scan writes ---------------------------------------------------------------

def _edit_line(run_dir, line_no: int, **fields) -> None:
    """Change fields of one journal line and write the checksum its new content has: an edit
    the checksum cannot catch, so only the ranges can."""
    path = run_dir / "journal.jsonl"
    lines = path.read_text().splitlines()
    data = json.loads(lines[line_no - 1])
    data.pop("sha256")
    data.update(fields)
    record = PointRecord(**data)
    lines[line_no - 1] = record.to_json()
    path.write_text("\n".join(lines) + "\n")


def _with_range_check_off(monkeypatch):
    import raptar_twin.records as records

    monkeypatch.setattr(records, "_check_ranges", lambda record: None)


@pytest.mark.parametrize("command", [
    ("report",), ("status",), ("export", "--format", "csv"), ("compare", "{run}"),
])
def test_a_journal_power_of_1e308_with_its_checksum_is_refused(run_copy, tmp_path, monkeypatch,
                                                               command):
    with monkeypatch.context() as m:
        _with_range_check_off(m)
        _edit_line(run_copy, 4, power_dbm=1e308)
    args = [a.replace("{run}", str(run_copy)) for a in command]
    if args[0] == "export":
        args += ["--out", str(tmp_path / "x.csv")]
    before = tree_hashes(tmp_path)
    assert_one_line(run_cli(args[0], run_copy, *args[1:]),
                    f"{run_copy / 'journal.jsonl'}: line 4.power_dbm: 1e+308 is outside "
                    "[-250, 60]")
    assert_untouched(before, tmp_path)


@pytest.mark.parametrize("name", sorted(RECORD_RANGES))
def test_every_journaled_number_is_held_to_its_range(name):
    low, high = RECORD_RANGES[name]
    base = dict(index=0, phi_deg=0.0, theta_deg=0.0, radius_m=0.08, status="measured",
                power_dbm=-30.0, valid=True)
    vector = {"q_rad": 7, "probe_position_true_m": 3, "dwell_increments_db": 2}.get(name)

    def record(value):
        fields = dict(base, **{name: [0.0] * (vector - 1) + [value] if vector else value})
        return PointRecord(**fields)

    lowest = low if low > 0 or name != "radius_m" else 1e-9  # a radius must also be > 0
    for value in (lowest, high):
        assert record(value)
    for value in (high + max(abs(high) * 1e-9, 1e-9), low - max(abs(low) * 1e-9, 1e-9)):
        with pytest.raises(ValueError, match=name):
            record(value)
