"""What an antenna engineer reads off the report at a glance must be true: a map pair is read
against one colour scale, a single-polarization report gives no H-plane width (its e_theta
reading there is the cross-polar component), and the noise floor and the dynamic-range mask
are drawn where they lie."""

from __future__ import annotations

import numpy as np
import pytest

from raptar_twin.analysis.beam_series import beam_comparisons
from raptar_twin.analysis.cuts import beamwidth_deg, principal_cut
from raptar_twin.analysis.metrics import compute_scan_metrics
from raptar_twin.analysis.number_format import fmt_num
from raptar_twin.analysis.report import render_report_md
from raptar_twin.analysis.report_figures import report_figures
from raptar_twin.analysis.report_inputs import ReportInputs
from raptar_twin.records import check_completeness
from tests.unit.test_report_views import (
    GRID_BEAMWIDTH_DEG,
    RADIUS_M,
    pattern_dbm,
    reference_of,
    scan,
)

#: The panels of a map figure that must share one colour scale, by their titles' start.
PAIRS = {"maps": ("measured", "reference"), "polarization_maps": ("co-polar:", "cross-polar:")}


def dual_scan():
    theta_reading = scan(noise_db=0.2)
    # A wider, 3 dB weaker beam in the e_phi reading: a second colour scale would hide that.
    phi_reading = [r.__class__(**{**r.__dict__, "power_dbm": r.power_dbm - 3.0})
                   for r in scan(noise_db=0.2, polarization="phi", width=0.005, seed=1)]
    return theta_reading, phi_reading


def map_scales(fig):
    """(title, (vmin, vmax)) of each map panel and the (vmin, vmax) of each colorbar."""
    panels, bars = [], []
    for ax in fig.axes:
        if getattr(ax, "_colorbar", None) is not None:
            norm = ax._colorbar.mappable.norm
            bars.append((norm.vmin, norm.vmax))
        elif ax.collections:
            norm = ax.collections[0].norm
            panels.append((ax.get_title(), (norm.vmin, norm.vmax)))
    return panels, bars


@pytest.mark.parametrize("polarizations", ["single", "dual"])
def test_every_map_pair_is_read_against_one_colour_scale_and_one_colorbar(polarizations):
    theta_reading, phi_reading = dual_scan()
    records = theta_reading + (phi_reading if polarizations == "dual" else [])
    ref = reference_of(theta_reading)
    figures = report_figures(records, ref, compute_scan_metrics(records, ref,
                                                                dynamic_range_db=20.0),
                             phi_reference=reference_of(phi_reading, 0.005))
    stems = [s for s in figures if s in PAIRS]
    assert stems == (["maps"] if polarizations == "single" else ["maps", "polarization_maps"])
    for stem in stems:
        panels, bars = map_scales(figures[stem])
        first, second = PAIRS[stem]
        [a] = [lim for title, lim in panels if title.startswith(first)]
        [b] = [lim for title, lim in panels if title.startswith(second)]
        assert a == b, f"{stem}: {first} and {second} on two colour scales"
        assert bars.count(a) == 1, f"{stem}: the pair needs exactly one colorbar"
        # The shared scale spans both panels' values, so neither saturates.
        values = [r.power_dbm for r in (theta_reading if stem == "maps" else records)
                  if r.valid]
        if stem == "maps":
            values += list(ref.values())
        assert a == pytest.approx((min(values), max(values)))
        assert len(bars) == len({lim for _, lim in panels})  # one colorbar per scale


def test_a_single_polarization_report_gives_no_h_plane_width_and_a_dual_one_does():
    theta_reading, phi_reading = dual_scan()
    ref = reference_of(theta_reading)
    single = compute_scan_metrics(theta_reading, ref, dynamic_range_db=20.0)
    text = render_report_md(ReportInputs(theta_reading, ref, single, "single",
                                         completeness=check_completeness(theta_reading,
                                                                         range(120))), [])
    # The pattern is rotationally symmetric: an H-plane width would be computable, and wrong
    # to print (the e_theta reading at phi = 90 deg is the DUT's cross-polar component).
    assert "H-plane width measured" not in text and "H-plane error" not in text
    assert "No H-plane width: a single-polarization scan reads e_theta" in text
    [beam] = beam_comparisons(theta_reading, ref)
    assert beam.measured.h_beamwidth_deg is None and beam.reference.h_beamwidth_deg is None
    assert beam.to_json_dict()["h_plane_reading"] is None
    cuts = report_figures(theta_reading, ref, single)["cuts"]
    h_title = cuts.axes[1].get_title()
    assert "cross-polar" in h_title and "-3 dB width" not in h_title.replace(
        "no -3 dB width", "")

    phi_ref = reference_of(phi_reading, 0.005)
    both = theta_reading + phi_reading
    dual = compute_scan_metrics(both, ref, dynamic_range_db=20.0)
    text = render_report_md(ReportInputs(both, ref, dual, "dual", phi_reference=phi_ref,
                                         completeness=check_completeness(both, range(120))), [])
    [beam] = beam_comparisons(both, ref, phi_ref)
    # By hand: the H-plane cut of the e_phi reference (-0.005 theta^2 dB) on 15 deg rings.
    phi, theta = [r.phi_deg for r in phi_reading], [r.theta_deg for r in phi_reading]
    h = principal_cut(phi, theta, [pattern_dbm(t, 0.005) for t in theta], 90.0)
    assert beam.reference.h_beamwidth_deg == pytest.approx(beamwidth_deg(h.angle_deg,
                                                                         h.power_db))
    assert beam.reference.h_beamwidth_deg > GRID_BEAMWIDTH_DEG + 5.0
    assert "H-plane width measured (deg)" in text
    assert f"| {fmt_num(beam.reference.h_beamwidth_deg)} |" in text


def test_the_noise_floor_and_the_mask_are_drawn_where_they_lie():
    records = scan(noise_db=0.0)  # peak -30 dBm, analyzer floor -70 dBm
    ref = reference_of(records)
    metrics = compute_scan_metrics(records, ref, dynamic_range_db=12.0)
    figures = report_figures(records, ref, metrics)
    for stem in ("cuts", "polar_cuts"):
        lines = {ln.get_label(): ln for ax in figures[stem].axes for ln in ax.lines}
        floor = lines["noise floor (-70.00 dBm)"]
        mask = lines["mask: 12 dB below the reference peak"]
        assert np.unique(floor.get_ydata()) == pytest.approx([-40.0])
        assert np.unique(mask.get_ydata()) == pytest.approx([-12.0])
    # The histogram: every point, and over it those the mask keeps (theta <= 30 deg: -9 dB at
    # 30, -20.25 dB at 45).
    [ax] = figures["error_histogram"].axes
    counts = [sum(p.get_height() for p in c) for c in ax.containers]
    kept = sum(1 for r in records if ref[r.index] >= -30.0 - 12.0)
    assert counts == [len(records), kept] and kept == 24 * 3
    assert f"n = {kept}" in ax.get_title()
    assert metrics.masked_errors.n == kept
    assert RADIUS_M == records[0].radius_m
