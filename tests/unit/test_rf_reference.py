"""Free-space reference: direct path at nominal poses, CSV export/import."""

from __future__ import annotations

import numpy as np
import pytest

from raptar_twin.analysis.reference_csv import (
    REFERENCE_COLUMNS,
    load_reference_csv,
    write_reference_csv,
)
from raptar_twin.errors import ScenarioError
from raptar_twin.geometry import make_transform, probe_pose
from raptar_twin.records import point_key
from raptar_twin.rf import RfConfig, build_rf_model
from raptar_twin.rf.reference import free_space_reference
from raptar_twin.scenario.grid import ScanPoint

CSV_PRECISION_DB = 1e-6


@pytest.fixture
def grid():
    T_dut = make_transform(None, [0.44, 0.17, 0.1225])
    points = [ScanPoint(i, phi, theta, 0.05) for i, (theta, phi) in
              enumerate((t, p) for t in (0.0, 15.0, 30.0) for p in (0.0, 120.0, 240.0))]
    poses = [probe_pose(T_dut, p.phi_deg, p.theta_deg, p.radius_m) for p in points]
    return T_dut, points, poses


def test_reference_is_the_noise_and_multipath_free_direct_path(grid):
    T_dut, points, poses = grid
    model = build_rf_model(RfConfig())  # multipath and noise on: the reference ignores both
    ref = free_space_reference(model, points, T_dut, poses)
    assert ref.shape == (len(points),)
    for p_ref, T in zip(ref, poses):
        lb = model.link_budget(T, T_dut)
        assert p_ref == lb.direct_power_dbm
    measured = [model.received_power_dbm(T, T_dut) for T in poses]
    assert np.max(np.abs(np.array(measured) - ref)) > 0.0  # multipath does change the scan


def test_reference_csv_round_trip(tmp_path, grid):
    T_dut, points, poses = grid
    ref = free_space_reference(build_rf_model(), points, T_dut, poses)
    path = tmp_path / "reference.csv"
    write_reference_csv(path, [(p.phi_deg, p.theta_deg, p.radius_m) for p in points], ref)
    assert path.read_text().splitlines()[0] == ",".join(REFERENCE_COLUMNS)
    rows = load_reference_csv(path)
    assert list(rows) == [point_key(p.phi_deg, p.theta_deg, p.radius_m) for p in points]
    np.testing.assert_allclose(list(rows.values()), ref, atol=CSV_PRECISION_DB)


def test_reference_input_errors(tmp_path, grid):
    T_dut, points, poses = grid
    with pytest.raises(ValueError, match="probe poses"):
        free_space_reference(build_rf_model(), points, T_dut, poses[:-1])
    bad = tmp_path / "bad.csv"
    bad.write_text("phi_deg,theta_deg,radius_m,power_dbm\n0,0,0.05,nan\n")
    with pytest.raises(ScenarioError, match="row 1.power_dbm"):
        load_reference_csv(bad)
    bad.write_text("phi,theta,r,p\n")
    with pytest.raises(ScenarioError, match="header"):
        load_reference_csv(bad)
