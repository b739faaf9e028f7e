"""report.py: plots are real PNG images, report.md carries the run's metric values."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest
from matplotlib import image as mpimg

from raptar_twin.analysis import figure_cache
from raptar_twin.analysis.figure_canvas import save_png
from raptar_twin.analysis.metrics import compute_scan_metrics, repeat_scan_mae
from raptar_twin.analysis.number_format import fmt_db, fmt_num, fmt_rho
from raptar_twin.analysis.report import render_report_md, write_report
from raptar_twin.analysis.report_figures import report_figures
from raptar_twin.analysis.report_inputs import ReportInputs
from raptar_twin.records import PointRecord, check_completeness
from raptar_twin.run_layout import RunLayout

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"
MIN_PLOT_PIXELS = 200  # a real figure is hundreds of pixels wide, never a stub
NOISE_DB = 0.4
THETAS_DEG = (0, 15, 30, 45, 60)
DPHI_DEG = 15.0
FORBIDDEN_MODULES = ("mujoco", "pyvisa", "ompl", "rerun", "matplotlib.pyplot", "franky")


def pattern_dbm(theta_deg: float) -> float:
    return -30.0 - 0.01 * theta_deg ** 2


def scan(seed: int, radii=(0.04,), unreachable=(7,), invalid=(11,)) -> list[PointRecord]:
    rng = np.random.default_rng(seed)
    out: list[PointRecord] = []
    for radius in radii:
        for theta in THETAS_DEG:
            for phi in np.arange(0.0, 360.0, DPHI_DEG):
                i = len(out)
                common = dict(index=i, phi_deg=float(phi), theta_deg=float(theta),
                              radius_m=radius, dwell_s=20.0, motion_s=3.0, settle_s=0.5,
                              acquire_s=0.2, planner="RRTConnect", planning_ms=10.0 + i % 7,
                              noise_floor_dbm=-70.0)
                power = float(pattern_dbm(theta) + NOISE_DB * rng.standard_normal())
                if i in unreachable:
                    out.append(PointRecord(status="unreachable", reason="IK: no candidate",
                                           **common | dict(dwell_s=0.0)))
                elif i in invalid:
                    out.append(PointRecord(status="invalid", power_dbm=-5.0,
                                           reason="above link-budget bound", **common))
                else:
                    out.append(PointRecord(status="measured", power_dbm=power, valid=True,
                                           **common))
    return out


def reference_for(records):
    return {(r.phi_deg, r.theta_deg, r.radius_m): pattern_dbm(r.theta_deg) for r in records}


def assert_png(path):
    data = path.read_bytes()
    assert data.startswith(PNG_MAGIC), path
    img = mpimg.imread(path)
    assert img.ndim == 3 and min(img.shape[:2]) >= MIN_PLOT_PIXELS, (path, img.shape)
    assert float(np.ptp(img[..., :3])) > 0.0, f"{path} is a blank image"


def test_write_report_produces_plots_and_metric_tables(tmp_path):
    records = scan(seed=1)
    ref = reference_for(records)
    metrics = compute_scan_metrics(records, ref, expected=len(records))
    report = write_report(tmp_path, ReportInputs(
        records, ref, metrics, "4 cm / 15 deg", {"seed": 1, "versions": {"numpy": np.__version__}}))
    assert report == tmp_path / "report.md"
    names = {p.name for p in (tmp_path / "plots").glob("*.png")}
    assert names == {"grid_status.png", "polar_cuts.png", "maps.png", "cuts.png",
                     "pattern3d.png", "error_histogram.png"}
    assert (tmp_path / "plots" / RunLayout.FIGURE_CACHE).is_file()
    for name in names:
        assert_png(tmp_path / "plots" / name)

    text = report.read_text()
    for value in (metrics.mae_db, metrics.rmse_db, metrics.std_db, metrics.snr_db,
                  metrics.max_prx_dbm, metrics.errors.min_abs_db,
                  metrics.errors.median_abs_db, metrics.errors.max_abs_db):
        assert fmt_db(value) in text
    assert fmt_rho(metrics.pearson) in text
    assert f"| {fmt_num(metrics.peak_theta_deg)} |" in text
    for heading in ("Table V", "Table VI", "Table VII", "Completeness", "Per theta ring"):
        assert heading in text
    completeness = check_completeness(records, range(len(records)))
    assert completeness.summary() in text
    assert "1 invalid [11]" in text and "1 unreachable [7]" in text
    assert fmt_num(metrics.timing.estimated_lab_s / 60.0) in text  # lab duration, minutes
    assert "| seed | 1 |" in text
    for name in names:
        assert f"(plots/{name})" in text
    assert not [p for p in tmp_path.rglob("*.tmp")]


def test_report_with_several_radii_writes_one_set_per_radius(tmp_path):
    records = scan(seed=2, radii=(0.04, 0.15))
    metrics = compute_scan_metrics(records, reference_for(records))
    write_report(tmp_path, ReportInputs(records, reference_for(records), metrics, "two radii"))
    names = {p.name for p in (tmp_path / "plots").iterdir()}
    for stem in ("grid_status", "polar_cuts", "maps"):
        assert {f"{stem}_r40mm.png", f"{stem}_r150mm.png"} <= names
    assert "error_histogram.png" in names
    text = (tmp_path / "report.md").read_text()
    assert "| 4 | 0 |" in text and "| 15 | 60 |" in text  # ring rows of both radii


def test_report_without_reference_still_complete_with_na(tmp_path):
    records = scan(seed=3, unreachable=(), invalid=())
    metrics = compute_scan_metrics(records)
    write_report(tmp_path, ReportInputs(records, None, metrics, "no-ref", {}))
    for name in ("grid_status.png", "polar_cuts.png", "maps.png", "error_histogram.png"):
        assert_png(tmp_path / "plots" / name)
    text = (tmp_path / "report.md").read_text()
    assert "| no-ref | n/a | n/a |" in text  # MAE / RMSE undefined
    assert fmt_db(metrics.max_prx_dbm) in text
    assert "complete: all 120 points measured once and valid" in text


def test_report_carries_repeat_scan_mae_and_the_polar_cuts(tmp_path):
    a, b = scan(seed=4), scan(seed=5)
    repeat = repeat_scan_mae(a, b)
    metrics = compute_scan_metrics(a, reference_for(a))
    write_report(tmp_path, ReportInputs(a, reference_for(a), metrics, "repeat", {}, repeat=repeat))
    text = (tmp_path / "report.md").read_text()
    assert f"| {fmt_db(repeat.mae_db)} | {repeat.points_compared} |" in text
    assert_png(tmp_path / "plots" / "polar_cuts.png")


def test_render_escapes_table_breaking_names():
    records = scan(seed=6, unreachable=(), invalid=())
    m = compute_scan_metrics(records)
    completeness = check_completeness(records, range(len(records)))
    text = render_report_md(ReportInputs(records, None, m, "a|b", completeness=completeness), [])
    assert "# Scan report: a\\|b" in text


@pytest.mark.parametrize("module", ["raptar_twin.campaign.journal", "raptar_twin.analysis.metrics",
                                    "raptar_twin.analysis.report"])
def test_pure_modules_import_no_backend(module):
    code = (f"import sys, {module}; bad = [m for m in {FORBIDDEN_MODULES!r} "
            "if m in sys.modules]; print(','.join(bad))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True).stdout.strip()
    assert out == "", f"{module} pulled in {out}"


def _pngs(run_dir):
    return {p.name: p.read_bytes() for p in (run_dir / "plots").glob("*.png")}


def test_report_draws_only_the_plots_whose_inputs_changed(tmp_path, monkeypatch):
    records = scan(seed=7, radii=(0.04, 0.15))
    ref = reference_for(records)
    metrics = compute_scan_metrics(records, ref)
    write_report(tmp_path, ReportInputs(records, ref, metrics, "two radii", {}))
    first = _pngs(tmp_path)
    drawn = []
    real_save = figure_cache.save_png
    monkeypatch.setattr(figure_cache, "save_png",
                        lambda fig, path, dpi=150: drawn.append(path.name) or real_save(fig, path, dpi))
    # The same run again: nothing to draw, report.md still rewritten with every plot.
    write_report(tmp_path, ReportInputs(records, ref, metrics, "two radii again", {}))
    assert drawn == [] and _pngs(tmp_path) == first
    text = (tmp_path / "report.md").read_text()
    assert "two radii again" in text and all(f"(plots/{n})" in text for n in first)
    # A new reference at the 15 cm points only: the plots drawn from it at 15 cm, and the
    # histogram of all errors, are redrawn; the 4 cm set and both grid-status plots stay.
    shifted = {key: v + (0.5 if key[2] == 0.15 else 0.0) for key, v in ref.items()}
    metrics2 = compute_scan_metrics(records, shifted)
    write_report(tmp_path, ReportInputs(records, shifted, metrics2, "two radii", {}))
    assert set(drawn) == {"polar_cuts_r150mm.png", "maps_r150mm.png", "cuts_r150mm.png",
                          "pattern3d_r150mm.png", "error_histogram.png"}
    after = _pngs(tmp_path)
    assert all(after[n] == first[n] for n in first if n not in drawn)
    assert after["maps_r150mm.png"] != first["maps_r150mm.png"]  # (peak-normalized views may not)
    # A deleted or altered plot file is drawn again, to the same bytes as before.
    drawn.clear()
    (tmp_path / "plots" / "grid_status_r40mm.png").unlink()
    (tmp_path / "plots" / "maps_r40mm.png").write_bytes(b"edited")
    write_report(tmp_path, ReportInputs(records, shifted, metrics2, "two radii", {}))
    assert sorted(drawn) == ["grid_status_r40mm.png", "maps_r40mm.png"]
    assert _pngs(tmp_path) == after


def test_report_plots_are_the_figures_report_figures_draws(tmp_path):
    """The kept-or-drawn bookkeeping changes no pixel: each PNG is its Figure saved."""
    records = scan(seed=8)
    ref = reference_for(records)
    metrics = compute_scan_metrics(records, ref)
    write_report(tmp_path, ReportInputs(records, ref, metrics, "one radius", {}))
    figures = report_figures(records, ref, metrics)
    for stem, fig in figures.items():
        save_png(fig, tmp_path / f"{stem}.png")
        assert (tmp_path / f"{stem}.png").read_bytes() == \
            (tmp_path / "plots" / f"{stem}.png").read_bytes(), stem
