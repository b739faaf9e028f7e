"""Both probe polarizations: the [grid] polarizations field, the (index, polarization) key of
records, completeness, the journal reader and writer, the rolled probe targets, the RF model's
cross-polar level, the dataset's co/cross/total power and the co/cross summary."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from raptar_twin.analysis.dataset import build_dataset
from raptar_twin.analysis.polarization import (
    polarization_section,
    polarization_summary,
    total_power_dbm,
)
from raptar_twin.campaign.journal import (
    JOURNAL_NAME,
    Journal,
    read_journal,
)
from raptar_twin.campaign.scan_csv import export_scan_csv
from raptar_twin.errors import ScenarioError
from raptar_twin.geometry import sphere_direction
from raptar_twin.records import (
    PointRecord,
    check_completeness,
    done_indices,
    done_keys,
    latest_by_index,
    latest_by_key,
)
from raptar_twin.rf import build_rf_model
from raptar_twin.scenario.grid import measurements, nominal_probe_poses, scan_points
from raptar_twin.scenario.spec import parse_scenario
from raptar_twin.scenario.spec import scenario_text_hash as scenario_hash

from ..cli_helpers import run_cli

GRID = """\
name = "pol"

[grid]
order = "rows"
{extra}

[[grid.shells]]
radius_m = 0.05
dphi_deg = 90
theta_deg = [0, 20]
"""


def scenario_text(extra: str = 'polarizations = ["theta", "phi"]') -> str:
    return GRID.format(extra=extra)


def rec(index: int, polarization: str = "theta", status: str = "measured",
        power: float = -30.0) -> PointRecord:
    """A record of grid point ``index`` of GRID (rows: 4 phi per ring, theta 0 then 20)."""
    phi, theta = 90.0 * (index % 4), 0.0 if index < 4 else 20.0
    if status == "measured":
        return PointRecord(index=index, phi_deg=phi, theta_deg=theta, radius_m=0.05,
                           status=status, power_dbm=power, valid=True, polarization=polarization)
    return PointRecord(index=index, phi_deg=phi, theta_deg=theta, radius_m=0.05, status=status,
                       reason="why", polarization=polarization)


# -- [grid] polarizations -------------------------------------------------------------------


def test_default_is_the_theta_polarization_only():
    assert parse_scenario(scenario_text(""), "s.toml").grid.polarizations == ("theta",)


@pytest.mark.parametrize("value", ['["theta", "phi"]', '["phi", "theta"]'])
def test_both_polarizations_are_stored_co_polar_first(value):
    grid = parse_scenario(scenario_text(f"polarizations = {value}"), "s.toml").grid
    assert grid.polarizations == ("theta", "phi")


@pytest.mark.parametrize("value,field,words", [
    ('["theta", "x"]', "grid.polarizations[1]",
     "unknown polarization 'x'; valid choices: phi, theta"),
    ('["theta", "theta"]', "grid.polarizations[1]", "'theta' is listed twice"),
    ('["phi"]', "grid.polarizations", "must include 'theta'"),
    ('[]', "grid.polarizations", "valid choices: theta, phi"),
    ('"theta"', "grid.polarizations", "must be a non-empty array"),
])
def test_bad_polarizations_are_refused_naming_the_field(value, field, words):
    with pytest.raises(ScenarioError) as exc:
        parse_scenario(scenario_text(f"polarizations = {value}"), "s.toml")
    assert exc.value.field == field and words in exc.value.problem


def test_refinement_and_a_second_polarization_are_refused_together():
    text = scenario_text() + "\n[grid.refine]\nbudget_points = 2\ntarget_db = 0.5\n"
    with pytest.raises(ScenarioError) as exc:
        parse_scenario(text, "s.toml")
    assert exc.value.field == "grid.polarizations" and "co-polar" in exc.value.problem


def test_validate_refuses_a_bad_polarization_in_one_line(tmp_path):
    path = tmp_path / "bad.toml"
    path.write_text(scenario_text('polarizations = ["theta", "horizontal"]'))
    result = run_cli("validate", path)
    assert result.returncode == 2 and "Traceback" not in result.stderr
    assert result.stderr.strip().splitlines() == [
        f"error: {path}: grid.polarizations[1]: unknown polarization 'horizontal'; valid "
        "choices: phi, theta"]


def test_the_shipped_dual_polarization_scenario_measures_both():
    from raptar_twin.scenario.loader import load_scenario

    scenario = load_scenario("table4_8cm_20deg_dualpol")
    assert scenario.grid.polarizations == ("theta", "phi")
    assert scenario.grid.point_count == 72


# -- the record and its key -----------------------------------------------------------------


def test_a_theta_record_serializes_exactly_as_before_the_field_existed():
    r = rec(1)
    assert "polarization" not in r.to_dict() and '"polarization"' not in r.to_json()
    assert r.scan_key == (1, "theta")


def test_a_phi_record_carries_its_polarization_and_round_trips():
    r = rec(1, "phi")
    line = r.to_json()
    assert '"polarization":"phi","sha256"' in line
    again = PointRecord.from_json(line, require_checksum=True)
    assert again == r and again.scan_key == (1, "phi") and again.checksum() != rec(1).checksum()


def test_an_unknown_polarization_is_refused():
    with pytest.raises(ScenarioError) as exc:
        PointRecord.from_dict(rec(1).to_dict() | {"polarization": "circular"})
    assert exc.value.field == "polarization" and "valid choices: theta, phi" in exc.value.problem


def test_latest_record_is_kept_per_index_and_polarization():
    records = [rec(0, status="fault"), rec(0, "phi", power=-60.0), rec(0, power=-31.0),
               rec(1, "phi", status="fault")]
    latest = latest_by_key(records)
    assert set(latest) == {(0, "theta"), (0, "phi"), (1, "phi")}
    assert latest[(0, "theta")].power_dbm == -31.0 and latest[(0, "phi")].power_dbm == -60.0
    assert {i: r.power_dbm for i, r in latest_by_index(records).items()} == {0: -31.0}
    assert set(latest_by_index(records, "phi")) == {0, 1}
    assert done_keys(records) == {(0, "theta"), (0, "phi")}
    assert done_indices(records, "phi") == {0} and done_indices(records) == {0}


def test_completeness_counts_every_point_in_every_polarization():
    both = ("theta", "phi")
    records = [rec(i, p) for i in range(3) for p in both]
    assert check_completeness(records, range(3), both).complete
    c = check_completeness(records[:-1] + [rec(1, "phi"), rec(2, "phi", "unreachable")],
                           range(4), both)
    assert c.expected == 8
    assert c.missing == (3, "3/phi")
    assert c.duplicated == ("1/phi",)
    assert c.unreachable == ("2/phi",)
    assert not c.accounted and "2 missing [3, 3/phi]" in c.summary()


def test_a_theta_and_a_phi_record_of_one_point_are_not_duplicates():
    c = check_completeness([rec(0), rec(0, "phi")], range(1))
    assert c.duplicated == () and c.unexpected == ("0/phi",)  # a phi reading nobody asked for


# -- the journal ----------------------------------------------------------------------------


def make_run(tmp_path, records, text=None):
    text = scenario_text() if text is None else text
    run_dir = tmp_path / "run"
    with Journal.create(run_dir, text, scenario_hash(text), {"seed": 0}) as journal:
        for r in records:
            journal.append(r)
    return run_dir


def test_the_journal_reads_and_resumes_on_the_index_and_polarization(tmp_path):
    records = [rec(0), rec(0, "phi"), rec(1, "phi", "fault"), rec(1, "phi")]
    run_dir = make_run(tmp_path, records)
    assert read_journal(run_dir / JOURNAL_NAME).records == tuple(records)
    state = Journal.resume(run_dir, scenario_hash(scenario_text()))
    with state.journal as journal:
        assert state.done_keys == {(0, "theta"), (0, "phi"), (1, "phi")}
        journal.append(rec(1))  # the same point's other polarization is still to do
        with pytest.raises(ValueError, match="point 1/phi is already settled"):
            journal.append(rec(1, "phi"))


def test_a_second_settled_record_of_a_polarization_is_refused_on_read(tmp_path):
    run_dir = make_run(tmp_path, [rec(0), rec(0, "phi")])
    with open(run_dir / JOURNAL_NAME, "a") as fh:
        fh.write(rec(0, "phi", power=-61.0).to_json() + "\n")
    with pytest.raises(ScenarioError) as exc:
        read_journal(run_dir / JOURNAL_NAME)
    assert exc.value.field == "line 3.index" and "point 0/phi was already settled" in \
        exc.value.problem


def test_a_polarization_the_grid_does_not_measure_is_refused_on_read(tmp_path):
    run_dir = make_run(tmp_path, [], text=scenario_text(""))
    with open(run_dir / JOURNAL_NAME, "a") as fh:
        fh.write(rec(0).to_json() + "\n" + rec(0, "phi").to_json() + "\n")
    with pytest.raises(ScenarioError) as exc:
        read_journal(run_dir / JOURNAL_NAME)
    assert exc.value.field == "line 2.polarization" and "polarizations: theta" in \
        exc.value.problem


def test_scan_csv_has_a_row_per_measurement_and_a_polarization_column(tmp_path):
    path = export_scan_csv([rec(1, "phi"), rec(1), rec(0)], tmp_path / "scan.csv")
    rows = [line.split(",") for line in path.read_text().splitlines()]
    assert rows[0][-1] == "polarization"
    assert [(r[0], r[-1]) for r in rows[1:]] == [("0", "theta"), ("1", "theta"), ("1", "phi")]
    single = export_scan_csv([rec(0)], tmp_path / "single.csv").read_text()
    assert "polarization" not in single


# -- scan order and probe targets -----------------------------------------------------------


def test_each_point_is_measured_in_both_polarizations_back_to_back_alternating():
    points = scan_points(parse_scenario(scenario_text(), "s.toml").grid)
    order = measurements(points[:3], ("theta", "phi"))
    assert [p.scan_key for p in order] == [(0, "theta"), (0, "phi"), (1, "phi"), (1, "theta"),
                                           (2, "theta"), (2, "phi")]
    assert measurements(points, ("theta",)) == points


def test_the_phi_target_is_the_theta_target_rolled_90_deg_about_boresight(tmp_path):
    scenario = parse_scenario(scenario_text(), str(tmp_path / "s.toml"))
    point = scan_points(scenario.grid)[5]  # phi 90, theta 20
    T_theta, T_phi = nominal_probe_poses(scenario, [point, replace(point, polarization="phi")])
    np.testing.assert_allclose(T_phi[:3, 3], T_theta[:3, 3], atol=1e-12)
    np.testing.assert_allclose(T_phi[:3, 2], T_theta[:3, 2], atol=1e-12)  # same boresight
    p, t = math.radians(point.phi_deg), math.radians(point.theta_deg)
    e_theta = np.array([math.cos(t) * math.cos(p), math.cos(t) * math.sin(p), -math.sin(t)])
    e_phi = np.array([-math.sin(p), math.cos(p), 0.0])
    assert abs(T_theta[:3, 0] @ e_theta) == pytest.approx(1.0, abs=1e-12)  # E along e_theta
    assert abs(T_phi[:3, 0] @ e_phi) == pytest.approx(1.0, abs=1e-12)  # E along e_phi
    assert T_phi[:3, 2] @ sphere_direction(point.phi_deg, point.theta_deg) == pytest.approx(-1.0)


def test_an_unreachable_roll_names_the_polarization():
    from raptar_twin.motion.point_motion import _for_roll

    point = scan_points(parse_scenario(scenario_text(), "s.toml").grid)[0]
    assert _for_roll(point, "no IK") == "no IK"
    assert _for_roll(replace(point, polarization="phi"), "no IK") == \
        "phi polarization (probe rolled 90 deg): no IK"


# -- RF: the cross-polar level on boresight -------------------------------------------------


def test_the_rolled_probe_on_boresight_reads_the_declared_discrimination(tmp_path):
    from raptar_twin.cell.scene import nominal_scene

    scenario = parse_scenario(scenario_text(), str(tmp_path / "s.toml"))
    model = build_rf_model(scenario.rf, base_dir=scenario.base_dir)
    dut = nominal_scene(scenario.rig).dut_pose()
    pole = scan_points(scenario.grid)[0]  # theta 0, phi 0: the probe's E-field along the DUT's
    co, cross = (model.link_budget(T, dut).total_power_dbm for T in nominal_probe_poses(
        scenario, [pole, replace(pole, polarization="phi")]))
    assert co - cross == pytest.approx(-scenario.rf.cross_pol_floor_db, abs=1.0)
    assert co - cross > 30.0  # not a level the floor alone would miss


# -- dataset and summary --------------------------------------------------------------------


EXPECTED = [(i, 90.0 * (i % 4), 0.0 if i < 4 else 20.0, 0.05) for i in range(8)]


def test_the_dataset_holds_both_polarizations_and_their_total_power():
    records = [rec(i, p, power=-30.0 - i if p == "theta" else -60.0 - i)
               for i in range(8) for p in ("theta", "phi")]
    planned = {(i, p): [0.0, 0.0, 0.1] for i in range(8) for p in ("theta", "phi")}
    reference = {i: -30.0 for i in range(8)} | {(i, "phi"): -65.0 for i in range(8)}
    ds = build_dataset(records, planned, reference, {"scenario": "s"}, EXPECTED,
                       ("theta", "phi"))
    assert ds.polarization.values.tolist() == ["theta", "phi"]
    cell = ds.sel(radius_m=0.05, theta_deg=20.0, phi_deg=90.0)  # index 5
    assert cell.power_dbm.values.tolist() == [-35.0, -65.0]
    assert cell.reference_dbm.values.tolist() == [-30.0, -65.0]
    assert cell.scan_index.values.tolist() == [5, 5]
    assert float(cell.total_power_dbm) == pytest.approx(10 * math.log10(10**-3.5 + 10**-6.5))
    assert float(cell.cross_polar_ratio_db) == pytest.approx(-30.0)
    single = build_dataset([r for r in records if r.polarization == "theta"],
                           {i: [0.0, 0.0, 0.1] for i in range(8)}, reference, {}, EXPECTED)
    assert single.polarization.values.tolist() == ["theta"] and "total_power_dbm" not in single


def test_total_power_sums_the_two_readings_in_milliwatts():
    assert total_power_dbm(-30.0, -30.0) == pytest.approx(-30.0 + 10 * math.log10(2))
    assert total_power_dbm(-30.0, -65.0) == pytest.approx(-30.0, abs=2e-3)


def test_summary_reads_the_discrimination_where_the_co_polar_pole_reading_peaks():
    co = {0: -30.0, 1: -45.0, 2: -31.0, 3: -44.0, 4: -33.0, 5: -50.0, 6: -34.0, 7: -52.0}
    records = [rec(i, power=v) for i, v in co.items()] + \
        [rec(i, "phi", power=v - 34.5 if i == 0 else -40.0) for i, v in co.items()]
    summary = polarization_summary(records, {"theta": {}, "phi": {}}, 8, 35.0)
    assert summary.boresight_xpd_db == pytest.approx(34.5) and summary.boresight_phi_deg == 0.0
    assert summary.pairs == 8 and summary.co.max_prx_dbm == -30.0
    assert summary.cross.peak_phi_deg == 90.0  # the first -40 dBm reading by index
    text = "\n".join(polarization_section(summary))
    assert "## Co- and cross-polar" in text and "34.50 dB; declared 35.00 dB" in text
    assert polarization_section(None) == []


def test_the_visiting_order_holds_every_measurement_and_stores_each_index_once():
    from raptar_twin.campaign.order import order_meta, stored_order, visiting_order
    from raptar_twin.scenario.loader import load_scenario

    scenario = load_scenario("table4_8cm_20deg_dualpol")
    order = visiting_order(scenario)
    assert sorted(p.scan_key for p in order) == sorted(
        (i, p) for i in range(72) for p in ("theta", "phi"))
    optimized = replace(scenario, grid=replace(scenario.grid, order="optimized"))
    tour = list(range(71, -1, -1))
    assert order_meta(optimized, stored_order(optimized, {"scan_order": tour}, "m")) == \
        {"scan_order": tour}
    assert [p.scan_key for p in stored_order(optimized, {"scan_order": tour}, "m")[:3]] == \
        [(71, "theta"), (71, "phi"), (70, "phi")]


def test_status_counts_measurements_and_names_the_last_ones_polarization(tmp_path):
    from raptar_twin.campaign.status import run_status

    run_dir = make_run(tmp_path, [rec(0), rec(0, "phi"), rec(1, "phi")])
    status = run_status(run_dir)
    assert status.settled == 3 and status.measured == 3
    last = status.to_json_dict()["last"]
    assert (last["index"], last["polarization"]) == (1, "phi")
