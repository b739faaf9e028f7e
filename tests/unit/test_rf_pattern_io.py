"""Pattern import/export round trips (CSV, CST farfield ASCII, HFSS CSV) and input errors."""

from __future__ import annotations

import os
import stat

import numpy as np
import pytest

from raptar_twin.errors import ScenarioError
from raptar_twin.rf import DutPattern, RfConfig, TablePattern, build_rf_model
from raptar_twin.rf.pattern_io import (
    detect_pattern_format,
    load_pattern,
    write_cst_farfield,
    write_hfss_csv,
    write_hfss_ffd,
    write_pattern_csv,
)
from raptar_twin.rf.patterns import sample_pattern

CST_PRECISION_DB = 1e-5  # 7 significant digits in the CST writer's %e
CSV_PRECISION_DB = 1e-7


@pytest.fixture
def table() -> TablePattern:
    return sample_pattern(DutPattern.from_config(RfConfig()), 5.0, 15.0, name="dut")


def assert_same(a: TablePattern, b: TablePattern, tol: float) -> None:
    np.testing.assert_allclose(a.theta_deg, b.theta_deg, atol=1e-9)
    np.testing.assert_allclose(a.phi_deg, b.phi_deg, atol=1e-9)
    np.testing.assert_allclose(a.gain_dbi_grid, b.gain_dbi_grid, atol=tol)


@pytest.mark.parametrize("fmt,writer,tol", [
    ("csv", write_pattern_csv, CSV_PRECISION_DB),
    ("cst", write_cst_farfield, CST_PRECISION_DB),
    ("hfss", write_hfss_csv, CSV_PRECISION_DB),
])
def test_round_trip(tmp_path, table, fmt, writer, tol):
    path = tmp_path / f"pattern.{fmt}.txt"
    writer(path, table)
    assert detect_pattern_format(path) == fmt
    assert_same(load_pattern(path), table, tol)
    assert_same(load_pattern(path, fmt), table, tol)


def test_cst_file_as_exported_with_extra_columns_and_theta_minus_180_to_180(tmp_path, table):
    """CST's other layout: theta -180..180, phi 0..180, plus component/phase/axial-ratio columns."""
    lines = ["Theta [deg.]  Phi   [deg.]  Abs(Realized Gain)[dBi   ]   Abs(Theta)[dBi   ]  "
             "Phase(Theta)[deg.]  Abs(Phi  )[dBi   ]  Phase(Phi  )[deg.]  Ax.Ratio[dB    ]",
             "-" * 150]
    for phi in table.phi_deg[table.phi_deg < 180.0]:
        for theta in np.arange(-180.0, 180.0 + 1e-9, 5.0):
            t, p = (theta, phi) if theta >= 0 else (-theta, phi + 180.0)
            g = float(table.gain_dbi(np.radians(t), np.radians(p)))
            lines.append(f"{theta:12.3f} {phi:12.3f} {g:14.6e} {g:14.6e} {0.0:10.3f} {-80.0:14.6e} {0.0:10.3f} {40.0:10.3e}")
    path = tmp_path / "cst_native.txt"
    path.write_text("\n".join(lines) + "\n")
    back = load_pattern(path)
    assert_same(back, table, CST_PRECISION_DB)


def test_hfss_with_several_frequencies_needs_freq_hz(tmp_path, table):
    path = tmp_path / "hfss.csv"
    t, p, g = table.samples()
    rows = ['"Freq [GHz]","Phi [deg]","Theta [deg]","dB(RealizedGainTotal) []"']
    for f_ghz, offset in ((58.0, -1.0), (60.5, 0.0), (63.0, 1.0)):
        rows += [f"{f_ghz},{b},{a},{c + offset}" for a, b, c in zip(t, p, g)]
    path.write_text("\n".join(rows) + "\n")
    with pytest.raises(ScenarioError, match="freq_hz"):
        load_pattern(path)
    assert_same(load_pattern(path, freq_hz=60.4e9), table, CSV_PRECISION_DB)
    high = load_pattern(path, freq_hz=62e9)
    np.testing.assert_allclose(high.gain_dbi_grid, table.gain_dbi_grid + 1.0, atol=1e-9)


def test_pattern_file_replaces_the_builtin_in_the_model(tmp_path, table):
    flat = TablePattern(table.theta_deg, table.phi_deg, np.full_like(table.gain_dbi_grid, 3.0))
    write_pattern_csv(tmp_path / "flat.csv", flat)
    model = build_rf_model(RfConfig(dut_pattern_file="flat.csv"), base_dir=tmp_path)
    assert float(model.dut_pattern.gain_dbi(0.3, 1.0)) == pytest.approx(3.0)


@pytest.mark.parametrize("fmt,content,match", [
    ("csv", "theta,phi,gain\n0,0,1\n", "header"),
    ("auto", "theta_deg,phi_deg,gain_dbi\n0,0,1\n180,0,x\n", "line 3"),
    ("auto", "theta_deg,phi_deg,gain_dbi\n0,0,1\n0,90,1\n90,0,1\n180,0,1\n180,90,1\n", "missing"),
    ("auto", "Theta [deg.]  Phi   [deg.]  Abs(E)[V/m   ]\n----\n0 0 1\n", r"\[dBi\]"),
    ("auto", '"Phi [deg]","Theta [deg]","mag(rE) [V]"\n0,0,1\n', "gain"),
    ("auto", '"Phi [rad]","Theta [deg]","dB(GainTotal) []"\n0,0,1\n', r"\[deg\]"),
    ("auto", "hello\n", "unrecognized"),
])
def test_malformed_files_name_file_and_line(tmp_path, fmt, content, match):
    path = tmp_path / "bad.txt"
    path.write_text(content)
    with pytest.raises(ScenarioError, match=match) as info:
        load_pattern(path, fmt)
    assert str(path) in str(info.value)


def test_missing_file_and_unknown_format(tmp_path, table):
    with pytest.raises(ScenarioError, match="not found"):
        load_pattern(tmp_path / "nope.csv")
    write_pattern_csv(tmp_path / "p.csv", table)
    with pytest.raises(ScenarioError, match="valid choices"):
        load_pattern(tmp_path / "p.csv", "ffs")


@pytest.mark.parametrize("name,writer", [
    ("p.csv", write_pattern_csv),
    ("p.cst.txt", write_cst_farfield),
    ("p.hfss.csv", write_hfss_csv),
    ("p.ffd", lambda path, pattern: write_hfss_ffd(path, pattern, 60.5e9)),
])
def test_pattern_files_get_the_umask_mode_and_leave_no_temp_file(tmp_path, table, name, writer):
    """Pattern files go through the package's one writer: mode 0644 under umask 022 (a
    temp file made with mkstemp would keep 0600 after the rename)."""
    old = os.umask(0o022)
    try:
        writer(tmp_path / name, table)
    finally:
        os.umask(old)
    assert stat.S_IMODE((tmp_path / name).stat().st_mode) == 0o644
    assert [p.name for p in tmp_path.iterdir()] == [name]
