"""The report's antenna views: principal-plane cuts, the 3-D pattern, maps on the sampled
angles, nothing drawn outside a figure, and report.md's beam table and measurement settings."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest
from matplotlib.text import Text

from raptar_twin.analysis.cuts import beamwidth_deg, principal_cut
from raptar_twin.analysis.metrics import compute_scan_metrics
from raptar_twin.analysis.beam_series import beam_comparisons
from raptar_twin.analysis.map_figures import grid_status_figure, maps_figure, object_effect_figure
from raptar_twin.analysis.number_format import fmt_deg, fmt_hz, fmt_num
from raptar_twin.analysis.pattern_figures import cuts_figure, pattern3d_figure
from raptar_twin.analysis.report import render_report_md, write_report
from raptar_twin.analysis.report_figures import report_figures
from raptar_twin.analysis.report_inputs import MeasurementSettings, ReportInputs
from raptar_twin.records import PointRecord, check_completeness
from raptar_twin.scenario.loader import load_scenario

THETAS_DEG = (0.0, 15.0, 30.0, 45.0, 60.0)
DPHI_DEG = 15.0
RADIUS_M = 0.08
# -30 - 0.01 theta^2 dBm: -3 dB at 17.32 deg; on 15 deg rings the crossing is interpolated
# between 15 deg (-2.25 dB) and 30 deg (-9 dB): 15 + 15 * 0.75 / 6.75 = 16.67 deg either side.
GRID_BEAMWIDTH_DEG = 2.0 * (15.0 + 15.0 * 0.75 / 6.75)


def pattern_dbm(theta_deg: float, width: float = 0.01) -> float:
    return -30.0 - width * theta_deg ** 2


def scan(statuses: dict[int, str] | None = None, noise_db: float = 0.3, seed: int = 0,
         polarization: str = "theta", width: float = 0.01,
         radius_m: float = RADIUS_M) -> list[PointRecord]:
    rng = np.random.default_rng(seed)
    statuses = statuses or {}
    out = []
    for theta in THETAS_DEG:
        for phi in np.arange(0.0, 360.0, DPHI_DEG):
            i = len(out)
            common = dict(index=i, phi_deg=float(phi), theta_deg=theta, radius_m=radius_m,
                          dwell_s=20.0, motion_s=3.0, settle_s=0.5, acquire_s=0.2,
                          planner="direct", planning_ms=1.0, noise_floor_dbm=-70.0,
                          polarization=polarization)
            status = statuses.get(i, "measured")
            if status == "measured":
                power = pattern_dbm(theta, width) + noise_db * float(rng.standard_normal())
                out.append(PointRecord(status="measured", power_dbm=power, valid=True, **common))
            else:
                out.append(PointRecord(status=status, reason=f"{status} here", **common))
    return out


def reference_of(records, width: float = 0.01) -> dict[int, float]:
    return {r.index: pattern_dbm(r.theta_deg, width) for r in records}


def texts_outside(fig) -> list[str]:
    """Every visible, non-empty text whose drawn extent leaves the figure (1 px tolerance)."""
    fig.canvas.draw()
    renderer = fig.canvas.get_renderer()
    width, height = fig.bbox.width, fig.bbox.height
    out = []
    for text in fig.findobj(Text):
        if not text.get_visible() or not text.get_text().strip():
            continue
        box = text.get_window_extent(renderer)
        if box.x0 < -1 or box.y0 < -1 or box.x1 > width + 1 or box.y1 > height + 1:
            out.append(f"{text.get_text()!r} at {box.bounds}")
    return out


def data_axes(fig):
    """The axes that carry data, not colorbars."""
    return [ax for ax in fig.axes if ax.get_xlabel() and ax.get_ylabel()]


def test_maps_axes_run_from_the_first_to_the_last_sampled_angle():
    records = scan()
    ref = reference_of(records)
    errors = {r.index: r.power_dbm - ref[r.index] for r in records}
    fig = maps_figure(records, ref, errors, RADIUS_M)
    axes = data_axes(fig)
    assert len(axes) == 3
    for ax in axes:
        assert ax.get_xlim() == pytest.approx((0.0, 345.0))
        assert ax.get_ylim() == pytest.approx((0.0, 60.0))  # not -7.5 .. 67.5
        assert set(ax.get_yticks()) <= set(THETAS_DEG)
    # The objects' RF-role map is drawn on the same grid.
    effect = object_effect_figure(records, {r.index: 0.1 * r.theta_deg for r in records},
                                  RADIUS_M, ["fascia"])
    [ax] = data_axes(effect)
    assert (ax.get_xlim(), ax.get_ylim()) == ((0.0, 345.0), (0.0, 60.0))


@pytest.mark.parametrize("view", ["grid_status", "maps", "cuts", "pattern3d"])
def test_no_text_is_drawn_outside_its_figure(view):
    # Every status in the legend: the longest legend the grid plot can have.
    records = scan({3: "invalid", 5: "unreachable", 8: "fault"})
    ref = reference_of(records)
    errors = {r.index: r.power_dbm - ref[r.index] for r in records if r.valid}
    fig = {"grid_status": lambda: grid_status_figure(records, RADIUS_M),
           "maps": lambda: maps_figure(records, ref, errors, RADIUS_M),
           "cuts": lambda: cuts_figure(records, ref, RADIUS_M),
           "pattern3d": lambda: pattern3d_figure(records, ref, RADIUS_M)}[view]()
    assert texts_outside(fig) == []
    if view == "grid_status":
        legend = fig.axes[0].get_legend()
        assert [t.get_text() for t in legend.get_texts()] == [
            "measured (117)", "invalid (1)", "unreachable (1)", "fault (1)"]
        labels = [t.get_text() for t in fig.axes[0].get_xticklabels()]
        assert "180°" in labels


def test_cuts_span_minus_to_plus_theta_max_normalized_to_the_peak():
    records = scan(noise_db=0.0)
    ref = reference_of(records)
    fig = cuts_figure(records, ref, RADIUS_M)
    e_ax, h_ax = fig.axes[:2]
    for ax in (e_ax, h_ax):
        assert ax.get_xlim() == pytest.approx((-60.0, 60.0))
        measured, reference = (line for line in ax.get_lines() if line.get_label() in
                               ("measured", "reference"))
        np.testing.assert_allclose(measured.get_xdata(), [-60, -45, -30, -15, 0, 15, 30, 45, 60])
        # 0 dB at the peak (the pattern's -30 dBm), -0.01 theta^2 dB elsewhere.
        np.testing.assert_allclose(measured.get_ydata(),
                                   -0.01 * np.asarray(measured.get_xdata()) ** 2, atol=1e-9)
        np.testing.assert_allclose(reference.get_ydata(), measured.get_ydata(), atol=1e-9)
    # A single-polarization scan: the E-plane has its width and beam axis; the H-plane shows
    # the e_theta readings there, the cross-polar component, and no width.
    assert f"-3 dB width {fmt_num(GRID_BEAMWIDTH_DEG)} deg" in e_ax.get_title()
    assert "axis 0.0 deg" in e_ax.get_title()
    assert "cross-polar" in h_ax.get_title() and "no -3 dB width" in h_ax.get_title()
    assert not [t for t in h_ax.texts if getattr(t, "arrow_patch", None) is not None]
    # The -3 dB width is drawn as a double arrow between the crossings, 3 dB below the peak.
    arrows = [t for t in e_ax.texts if getattr(t, "arrow_patch", None) is not None]
    assert len(arrows) == 2
    xs = sorted([arrows[0].xy[0], arrows[0].xyann[0]])
    assert xs == pytest.approx([-GRID_BEAMWIDTH_DEG / 2, GRID_BEAMWIDTH_DEG / 2])
    assert arrows[0].xy[1] == pytest.approx(-3.0)


def test_beam_comparison_against_hand_computed_widths_and_a_squinted_measurement():
    ref_records = scan(noise_db=0.0)
    ref = reference_of(ref_records)
    # Measured beam steered 15 deg toward phi = 0: peak on the theta = 15 ring at phi = 0.
    squinted = [replace(r, power_dbm=-30.0 - 0.01 * _off_axis_deg(r.phi_deg, r.theta_deg, 0.0,
                                                                  15.0) ** 2)
                for r in ref_records]
    [beam] = beam_comparisons(squinted, ref)
    assert beam.radius_m == RADIUS_M
    assert beam.reference.e_beamwidth_deg == pytest.approx(GRID_BEAMWIDTH_DEG)
    # A single-polarization scan has no co-polar reading in the H-plane: no width there.
    assert beam.h_plane_reading is None
    assert beam.reference.h_beamwidth_deg is None and beam.measured.h_beamwidth_deg is None
    assert (beam.measured.peak_phi_deg, beam.measured.peak_theta_deg) == (0.0, 15.0)
    assert (beam.reference.peak_phi_deg, beam.reference.peak_theta_deg) == (0.0, 0.0)
    assert beam.peak_error_deg == pytest.approx(15.0)
    # The squinted E-plane cut, by hand: samples -0.01 (a - 15)^2 at a = -60..60 step 15.
    angles = np.arange(-60.0, 61.0, 15.0)
    by_hand = beamwidth_deg(angles, -0.01 * (angles - 15.0) ** 2)
    assert beam.measured.e_beamwidth_deg == pytest.approx(by_hand)
    assert beam.e_beamwidth_error_deg == pytest.approx(by_hand - GRID_BEAMWIDTH_DEG)
    assert beam.measured.e_peak_deg == pytest.approx(15.0)


def _off_axis_deg(phi_deg, theta_deg, beam_phi_deg, beam_theta_deg) -> float:
    def unit(phi, theta):
        p, t = math.radians(phi), math.radians(theta)
        return np.array([math.sin(t) * math.cos(p), math.sin(t) * math.sin(p), math.cos(t)])

    c = float(np.clip(unit(phi_deg, theta_deg) @ unit(beam_phi_deg, beam_theta_deg), -1, 1))
    return math.degrees(math.acos(c))


def test_dual_polarization_cuts_the_h_plane_from_the_e_phi_readings():
    theta_reading = scan(noise_db=0.0)
    # A wider beam in the e_phi reading: the H-plane must show its width, not the e_theta one.
    phi_reading = scan(noise_db=0.0, polarization="phi", width=0.005)
    ref = reference_of(theta_reading)
    phi_ref = reference_of(phi_reading, width=0.005)
    [beam] = beam_comparisons(theta_reading + phi_reading, ref, phi_ref)
    phi, theta = [r.phi_deg for r in phi_reading], [r.theta_deg for r in phi_reading]
    h = principal_cut(phi, theta, [pattern_dbm(t, 0.005) for t in theta], 90.0)
    assert beam.h_plane_reading == "phi"
    assert beam.measured.h_beamwidth_deg == pytest.approx(beamwidth_deg(h.angle_deg,
                                                                        h.power_db))
    assert beam.measured.h_beamwidth_deg > GRID_BEAMWIDTH_DEG + 5.0
    assert beam.measured.e_beamwidth_deg == pytest.approx(GRID_BEAMWIDTH_DEG)
    assert beam.h_beamwidth_error_deg == pytest.approx(0.0)
    fig = cuts_figure(theta_reading, ref, RADIUS_M, phi_reading, phi_ref)
    assert "e_phi reading" in fig.axes[1].get_title()
    # Without a reference for the e_phi readings the H-plane comparison is undefined.
    [alone] = beam_comparisons(theta_reading + phi_reading, ref)
    assert alone.reference.h_beamwidth_deg is None and alone.h_beamwidth_error_deg is None


def test_report_figures_include_the_views_per_radius_and_the_beam_table_a_row_each():
    records = scan() + [replace(r, index=r.index + 120, radius_m=0.15) for r in scan(seed=1)]
    ref = reference_of(records)
    metrics = compute_scan_metrics(records, ref)
    figures = report_figures(records, ref, metrics)
    for stem in ("cuts", "pattern3d"):
        assert {f"{stem}_r80mm", f"{stem}_r150mm"} <= set(figures)
    assert sum(ax.name == "3d" for ax in figures["pattern3d_r80mm"].axes) == 2
    completeness = check_completeness(records, range(240))
    text = render_report_md(ReportInputs(records, ref, metrics, "two radii",
                                         completeness=completeness), [])
    assert "## Beam: peak, beam direction and -3 dB widths" in text
    assert "| 8 | (" in text and "| 15 | (" in text  # one beam row per radius


def test_report_md_beam_table_and_measurement_settings(tmp_path):
    records = scan(noise_db=0.0)
    ref = reference_of(records)
    metrics = compute_scan_metrics(records, ref)
    settings = MeasurementSettings("8 cm shell | lab B", 60.5e9, 20e6, 1e6, 3e5, 1001,
                                   "fixed", 20.0, 1.0, 20.0, 60.5e9)
    write_report(tmp_path, ReportInputs(records, ref, metrics, "views", {}, settings=settings))
    assert {"cuts.png", "pattern3d.png"} <= {p.name for p in (tmp_path / "plots").iterdir()}
    text = (tmp_path / "report.md").read_text()
    width = fmt_num(GRID_BEAMWIDTH_DEG)
    row = (f"| 8 | (0.0, 0.0) | (0.0, 0.0) | (0.0, 0.0) | (0.0, 0.0) | 0.0 | {width} | "
           f"{width} | 0.0 |")
    assert row + "\n" in text  # and no H-plane columns after it
    assert "No H-plane width" in text and "H-plane width measured" not in text
    settings_part = text[text.index("## Measurement settings"):text.index("## Completeness")]
    assert "8 cm shell \\| lab B" in settings_part
    for row in ("| centre frequency | 60.5 GHz |", "| span | 20 MHz |", "| RBW | 1 MHz |",
                "| VBW | 300 kHz |", "| dwell | 20 s per point |"):
        assert row in settings_part
    adaptive = MeasurementSettings("", 60.5e9, 20e6, 1e6, 1e6, 1001, "adaptive", 20.0, 2.0,
                                   12.0, 60.5e9)
    text = render_report_md(ReportInputs(records, ref, metrics, "views",
                                         completeness=check_completeness(records, range(120)),
                                         settings=adaptive), [])
    assert "| dwell | adaptive, 2-12 s per point |" in text


def test_measurement_settings_come_from_the_scenario():
    scenario = load_scenario("table4_8cm_20deg")
    s = MeasurementSettings.of(scenario)
    a = scenario.acquisition
    assert (s.center_freq_hz, s.span_hz, s.rbw_hz, s.dwell_s) == (
        a.center_freq_hz, a.span_hz, a.rbw_hz, a.dwell_s)
    assert s.description == scenario.description and "8 cm" in s.description


def test_numbers_never_read_minus_zero():
    assert fmt_deg(-0.04) == "0.0" and fmt_deg(-0.0) == "0.0"
    assert fmt_deg(-0.06) == "-0.1" and fmt_deg(None) == "n/a"
    assert fmt_num(-0.004, 2) == "0.00" and fmt_num(-0.0004, 3) == "0.000"
    assert fmt_num(-0.006, 2) == "-0.01" and fmt_num(float("nan")) == "n/a"


def test_frequencies_in_their_largest_whole_unit():
    assert fmt_hz(60.5e9) == "60.5 GHz"
    assert fmt_hz(20e6) == "20 MHz"
    assert fmt_hz(999e3) == "999 kHz"
    assert fmt_hz(50.0) == "50 Hz"
