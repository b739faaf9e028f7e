"""The run dataset: labelled cells hold each point's effective record, units and metadata ride
along, and the exports read back."""

from __future__ import annotations

import numpy as np
import pytest

from raptar_twin.analysis.dataset import (
    NOT_SAMPLED,
    build_dataset,
    open_dataset,
    write_dataset,
)
from raptar_twin.analysis.export import cst_pattern, export_dataset
from raptar_twin.analysis.reference_csv import load_reference_csv
from raptar_twin.errors import ScenarioError
from raptar_twin.records import STATUSES, PointRecord, point_key
from raptar_twin.rf.pattern_io import read_cst_farfield

# Two shells: 5 cm every 90 deg at theta 0/30, 8 cm every 180 deg at theta 30.
EXPECTED = [(i, phi, theta, 0.05) for i, (theta, phi) in enumerate(
    [(0, 0), (0, 90), (0, 180), (0, 270), (30, 270), (30, 180), (30, 90), (30, 0)])] + \
    [(8, 0.0, 30.0, 0.08), (9, 180.0, 30.0, 0.08)]


def _record(i, phi, theta, radius, **kw) -> PointRecord:
    base = dict(index=i, phi_deg=phi, theta_deg=theta, radius_m=radius, status="measured",
                power_dbm=-30.0 - i, valid=True, lab_time_s=10.0 * i, noise_floor_dbm=-60.0,
                q_rad=tuple(0.1 * i + 0.4 * j - 1.2 for j in range(7)),  # within the joint range
                probe_position_true_m=(0.4, 0.1, 0.2 + i))
    base.update(kw)
    return PointRecord(**base)


@pytest.fixture
def dataset():
    records = [_record(*p) for p in EXPECTED]
    records[3] = _record(*EXPECTED[3], status="invalid", valid=False, reason="too low",
                         power_dbm=-95.0)
    # a fault, then the retry: the retry is what the cell shows
    records.insert(5, _record(*EXPECTED[5], status="fault", valid=False, reason="reflex",
                              power_dbm=None))
    planned = {p[0]: (0.0, 0.0, float(p[0])) for p in EXPECTED}
    reference = {p[0]: -29.5 - p[0] for p in EXPECTED}
    return build_dataset(records, planned, reference, {"scenario": "s", "seed": 3,
                                                       "versions": {"numpy": "2"}}, EXPECTED)


def test_every_point_lands_in_its_cell_with_its_last_record(dataset):
    ds = dataset
    assert ds.sizes == {"radius_m": 2, "theta_deg": 2, "phi_deg": 4, "polarization": 1,
                        "joint": 7, "xyz": 3}
    for i, phi, theta, radius in EXPECTED:
        cell = ds.sel(radius_m=radius, theta_deg=theta, phi_deg=phi, polarization="theta")
        assert int(cell.scan_index) == i
        if i == 3:
            assert STATUSES[int(cell.status)] == "invalid" and np.isnan(cell.power_dbm)
            assert float(cell.power_raw_dbm) == -95.0
            continue
        assert STATUSES[int(cell.status)] == "measured"
        assert float(cell.power_dbm) == -30.0 - i
        assert float(cell.error_db) == pytest.approx(-0.5)
        assert cell.q_rad.values.tolist() == pytest.approx([0.1 * i + 0.4 * j - 1.2
                                                            for j in range(7)])
        assert cell.probe_position_planned_m.values.tolist() == [0.0, 0.0, float(i)]
    unsampled = ds.sel(radius_m=0.08, theta_deg=0.0, polarization="theta")
    assert (unsampled.status.values == NOT_SAMPLED).all()
    assert np.isnan(unsampled.power_dbm.values).all()


def test_units_and_run_metadata_are_attributes(dataset, tmp_path):
    assert dataset.power_dbm.attrs["units"] == "dBm"
    assert dataset.q_rad.attrs["units"] == "rad"
    assert dataset.theta_deg.attrs["units"] == "deg"
    path = write_dataset(dataset, tmp_path / "run.nc")
    back = open_dataset(path)
    assert back.attrs["seed"] == 3 and back.attrs["versions"] == '{"numpy": "2"}'
    assert back.attrs["Conventions"] == "CF-1.10"
    # CF flags: every code a variable can hold is named.
    for name in ("status", "valid"):
        flags = back[name].attrs
        assert set(np.unique(back[name].values)) <= set(flags["flag_values"].tolist())
        assert len(flags["flag_meanings"].split()) == len(flags["flag_values"])
    assert back.equals(dataset)


def test_the_csv_export_is_a_reference_file(dataset, tmp_path):
    path = export_dataset(dataset, "csv", tmp_path / "out" / "p.csv")
    reference = load_reference_csv(path)
    assert len(reference) == len(EXPECTED) - 1  # the invalid point is left out
    assert reference[point_key(90, 30, 0.05)] == pytest.approx(-36.0)


def test_the_cst_export_reads_back_as_the_relative_pattern(dataset, tmp_path):
    with pytest.raises(ScenarioError, match="several radii"):
        cst_pattern(dataset, None, "run")
    with pytest.raises(ScenarioError, match="no valid measurement"):  # the invalid point
        cst_pattern(dataset, 0.05, "run")
    full = dataset.copy(deep=True)
    full["power_dbm"] = full.power_raw_dbm
    path = export_dataset(full.sel(radius_m=[0.05]), "cst", tmp_path / "p.txt")
    pattern = read_cst_farfield(path)
    assert pattern.theta_deg.tolist() == [0.0, 30.0]
    assert pattern.gain_dbi_grid.max() == 0.0
    raw = full.power_raw_dbm.sel(radius_m=0.05, polarization="theta").values
    assert pattern.gain_dbi_grid == pytest.approx(raw - raw.max(), abs=1e-5)


def test_an_unknown_export_format_lists_the_choices(dataset, tmp_path):
    with pytest.raises(ScenarioError, match="valid choices: netcdf, csv, cst"):
        export_dataset(dataset, "hdf4", tmp_path / "x")
    assert not (tmp_path / "x").exists()
