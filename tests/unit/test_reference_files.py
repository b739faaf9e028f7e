"""Reference files: HFSS .ffd fields to gain, type detection, and the one-line refusals of
missing columns, non-finite numbers and directions given twice."""

from __future__ import annotations

import math
import re

import numpy as np
import pytest

from raptar_twin.analysis.reference_files import (
    REFERENCE_TYPES,
    detect_reference_type,
    load_reference_file,
)
from raptar_twin.errors import ScenarioError
from raptar_twin.rf.config import RfConfig
from raptar_twin.rf.pattern_io import (
    ETA0_OHM,
    load_pattern,
    read_hfss_ffd,
    write_cst_farfield,
    write_hfss_csv,
    write_hfss_ffd,
    write_pattern_csv,
)
from raptar_twin.rf.patterns import DutPattern, sample_pattern

FREQ_HZ = 60.5e9
UNIT_GAIN_FIELD_V = math.sqrt(ETA0_OHM / (2 * math.pi))  # |rE| of 0 dBi for 1 W incident


def _ffd_text(fields: list[tuple[float, float, float, float]], freqs=(FREQ_HZ,)) -> str:
    lines = ["0 180 3", "0 270 4", f"Frequencies {len(freqs)}"]
    for f in freqs:
        lines += [f"Frequency {f:g}"] + [" ".join(f"{v:.10g}" for v in row) for row in fields]
    return "\n".join(lines) + "\n"


def _unit_fields():
    """theta 0/90/180 x phi 0/90/180/270 (theta outer), all 0 dBi split over both components."""
    a = UNIT_GAIN_FIELD_V / math.sqrt(2)
    return [(a, 0.0, 0.0, a)] * 12


def test_ffd_fields_give_the_realized_gain_of_hfss_1w_convention(tmp_path):
    fields = _unit_fields()
    fields[5] = (0.0, 2 * UNIT_GAIN_FIELD_V, 0.0, 0.0)  # theta 90, phi 90: |rE| doubled, +6.02 dB
    path = tmp_path / "horn.ffd"
    path.write_text(_ffd_text(fields))
    pattern = read_hfss_ffd(path)
    assert list(pattern.theta_deg) == [0, 90, 180] and list(pattern.phi_deg) == [0, 90, 180, 270]
    expected = np.zeros((3, 4))
    expected[1, 1] = 20 * math.log10(2)
    assert pattern.gain_dbi_grid == pytest.approx(expected, abs=1e-9)
    # Another incident power scales the gain: 2 W of input for the same field is -3.01 dB.
    assert read_hfss_ffd(path, incident_power_w=2.0).gain_dbi_grid == pytest.approx(
        expected - 10 * math.log10(2), abs=1e-9)


def test_ffd_with_several_frequencies_takes_the_nearest(tmp_path):
    low = _unit_fields()
    path = tmp_path / "two.ffd"
    text = _ffd_text(low, freqs=(59e9,)).splitlines()
    text[2] = "Frequencies 2"
    doubled = [(2 * a, b, c, d) for a, b, c, d in low]  # +6.02 dB everywhere at 61 GHz
    text += ["Frequency 6.1e10"] + [" ".join(f"{v:.10g}" for v in row) for row in doubled]
    path.write_text("\n".join(text) + "\n")
    assert read_hfss_ffd(path, freq_hz=60.9e9).gain_dbi_grid.max() > 3.0
    assert read_hfss_ffd(path, freq_hz=59.2e9).gain_dbi_grid.max() < 0.1
    with pytest.raises(ScenarioError, match="2 frequencies"):
        read_hfss_ffd(path)


def test_every_writer_round_trips_the_twin_dut(tmp_path):
    pattern = sample_pattern(DutPattern.from_config(RfConfig()), 5.0, 5.0)
    writers = {"cst.txt": lambda p: write_cst_farfield(p, pattern),
               "hfss.csv": lambda p: write_hfss_csv(p, pattern, FREQ_HZ),
               "dut.ffd": lambda p: write_hfss_ffd(p, pattern, FREQ_HZ),
               "pattern.csv": lambda p: write_pattern_csv(p, pattern)}
    kinds = {"cst.txt": "cst", "hfss.csv": "hfss-csv", "dut.ffd": "hfss-ffd",
             "pattern.csv": "pattern-csv"}
    for name, write in writers.items():
        write(tmp_path / name)
        assert detect_reference_type(tmp_path / name) == kinds[name]
        loaded = load_reference_file(tmp_path / name, freq_hz=FREQ_HZ)
        assert loaded.kind == kinds[name] and loaded.powers_dbm is None
        assert loaded.description == REFERENCE_TYPES[kinds[name]]
        assert loaded.pattern.gain_dbi_grid == pytest.approx(pattern.gain_dbi_grid, abs=1e-5)
    # The .ffd field is the x-polarized antenna's: on the E-plane cut (phi 0) along e_theta.
    rows = (tmp_path / "dut.ffd").read_text().splitlines()[4:]
    phi_count = pattern.phi_deg.size
    theta_30_phi_0 = [float(v) for v in rows[6 * phi_count].split()]  # theta = 30 deg, phi = 0
    assert theta_30_phi_0[0] > 0 and theta_30_phi_0[2] == pytest.approx(0.0, abs=1e-9)
    theta_30_phi_90 = [float(v) for v in rows[6 * phi_count + 18].split()]  # phi = 90 deg
    assert theta_30_phi_90[0] == pytest.approx(0.0, abs=1e-6) and theta_30_phi_90[2] < 0


@pytest.mark.parametrize("text,needle", [
    ("Theta [deg.]  Phi   [deg.]  Abs(Gain)[dBi   ]\n----\n0 0 5\n10 0 nan\n",
     "line 4: Abs(Gain) must be finite"),
    ("Theta [deg.]  Phi   [deg.]  Abs(Gain)[dBi   ]\n----\n0 0 5\n10 0\n",
     "line 4: expected >= 3 columns"),
    ("Theta [deg.]  Phi   [deg.]  Abs(Gain)[dBi   ]\n----\n0 0 5\n0 90 5\n0 0 5\n",
     "line 5: direction theta=0, phi=0 deg already given on line 3"),
    ('"Phi [deg]","Theta [deg]"\n0,0\n', "no gain column"),
    ('"Phi [deg]","Theta [deg]","dB(GainTotal) []"\n0,0,1\n0,10,inf\n', "must be finite"),
    ('"Phi [deg]","Theta [deg]","dB(GainTotal) []"\n0,0,1\n90,0,1\n0,0,1\n', "already given"),
])
def test_far_field_exports_with_bad_rows_are_refused_in_one_line(tmp_path, text, needle):
    path = tmp_path / ("bad.csv" if text.startswith('"') else "bad.txt")
    path.write_text(text)
    with pytest.raises(ScenarioError, match=re.escape(needle)) as info:
        load_reference_file(path)
    assert str(info.value).startswith(f"{path}: ") and "\n" not in str(info.value)


def test_ffd_refusals_name_the_line(tmp_path):
    fields = _unit_fields()
    path = tmp_path / "bad.ffd"
    path.write_text(_ffd_text(fields).replace(f"{fields[0][0]:.10g} 0 0", "nan 0 0", 1))
    with pytest.raises(ScenarioError, match="line 5: field must be finite"):
        load_reference_file(path)
    path.write_text("\n".join(_ffd_text(fields).splitlines()[:-2]) + "\n")  # two rows short
    with pytest.raises(ScenarioError, match="line 15: expected 4 columns"):
        load_reference_file(path)
    path.write_text(_ffd_text(fields).replace("0 270 4", "0 270 four"))
    with pytest.raises(ScenarioError, match="line 2: phi count is not a number"):
        load_reference_file(path)


@pytest.mark.parametrize("text,needle", [
    ("phi_deg,theta_deg,radius_m\n0,0,0.08\n", "missing column 'power_dbm'"),
    ("phi_deg,theta_deg,radius_m,power_dbm\n0,0,0.08,nan\n", "row 1.power_dbm: must be finite"),
    ("phi_deg,theta_deg,radius_m,power_dbm\n0,0,0.08,-30\n360,0,0.08,-30\n",
     "row 2: duplicate point"),
])
def test_power_csvs_with_bad_rows_are_refused(tmp_path, text, needle):
    path = tmp_path / "power.csv"
    path.write_text(text)
    assert detect_reference_type(path) == "power-csv"
    with pytest.raises(ScenarioError, match=needle):
        load_reference_file(path)


def test_unknown_types_directories_and_other_files(tmp_path):
    with pytest.raises(ScenarioError, match="is a directory"):
        load_reference_file(tmp_path)
    with pytest.raises(ScenarioError, match="file not found"):
        load_reference_file(tmp_path / "nothing.csv")
    other = tmp_path / "notes.txt"
    other.write_text("hello\n")
    with pytest.raises(ScenarioError, match="not a reference file this report reads"):
        load_reference_file(other)
    with pytest.raises(ScenarioError, match="unknown reference type 'cst2'"):
        load_reference_file(other, "cst2")
    broken = tmp_path / "broken.nc"
    broken.write_bytes(b"\x89HDF\r\n\x1a\n" + b"\0" * 64)
    with pytest.raises(ScenarioError, match="not a readable NetCDF run dataset"):
        load_reference_file(broken)
    # An explicit type overrides the detection: a CST file read as a power CSV lacks columns.
    cst = tmp_path / "cst.txt"
    write_cst_farfield(cst, sample_pattern(DutPattern.from_config(RfConfig()), 30.0, 30.0))
    assert load_pattern(cst).name == "cst"
    with pytest.raises(ScenarioError, match="missing column"):
        load_reference_file(cst, "power-csv")
