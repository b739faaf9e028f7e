"""The report's antenna-pattern figures: the E- and H-plane cuts with their -3 dB widths (on
cartesian and on polar axes, in dB below the sphere's peak, with the noise floor and the
dynamic-range mask as lines), the 3-D view of the sampled cap, and the error histogram over
every point and over the points above the mask. One builder per figure."""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from matplotlib import colormaps
from matplotlib.cm import ScalarMappable
from matplotlib.colors import Normalize
from matplotlib.figure import Figure
from mpl_toolkits.mplot3d import Axes3D

from raptar_twin.analysis.beam_series import (
    CutSeries,
    cut_series,
    measured_by_index,
    reference_of,
)
from raptar_twin.analysis.cuts import (
    E_PLANE_PHI_DEG,
    Cut,
    H_PLANE_PHI_DEG,
    HALF_POWER_DB,
    beam_edges_deg,
    peak_angle_deg,
    principal_cut,
)
from raptar_twin.analysis.figure_canvas import DYNAMIC_RANGE_DB, grid_array, new_figure, no_data
from raptar_twin.analysis.metrics import ScanMetrics
from raptar_twin.analysis.number_format import fmt_db, fmt_deg
from raptar_twin.analysis.polarization import total_power_dbm
from raptar_twin.records import PointRecord


#: The polar cuts' radius spans at most this many dB below the peak.
POLAR_RANGE_MAX_DB = 60.0


@dataclass(frozen=True)
class FloorLines:
    """The levels the cuts draw as lines: the analyzer's noise floor (dBm) and the
    dynamic-range mask (dB below the reference peak); None: not drawn."""

    noise_floor_dbm: float | None = None
    dynamic_range_db: float | None = None


def _plane_cuts(series: Sequence[CutSeries], plane: str) -> list[tuple[CutSeries, Cut]]:
    """Each series' cut through the plane (``"E"``, ``"H"``), normalized to its sphere's peak."""
    out = []
    phi_cut = E_PLANE_PHI_DEG if plane == "E" else H_PLANE_PHI_DEG
    for s in series:
        samples = s.e_plane if plane == "E" else s.h_plane
        if not samples or s.peak_db is None:
            continue
        phi, theta, power = (np.array(c) for c in zip(*samples))
        cut = principal_cut(phi, theta, power - s.peak_db, phi_cut)
        if len(cut):
            out.append((s, cut))
    return out


def _floor_levels(series: Sequence[CutSeries], floors: FloorLines
                  ) -> list[tuple[str, float, str]]:
    """(label, level in dB re the series' peak, colour) of the noise floor (re the measured
    peak) and the mask (re the reference's co-polar peak)."""
    out = []
    by_label = {s.label: s for s in series if s.peak_db is not None}
    measured, reference = by_label.get("measured"), by_label.get("reference")
    if floors.noise_floor_dbm is not None and measured is not None:
        out.append((f"noise floor ({fmt_db(floors.noise_floor_dbm)} dBm)",
                    floors.noise_floor_dbm - measured.peak_db, "0.35"))
    if floors.dynamic_range_db is not None and reference is not None and reference.e_plane:
        co_peak = max(v for _, _, v in reference.e_plane)
        out.append((f"mask: {floors.dynamic_range_db:g} dB below the reference peak",
                    co_peak - floors.dynamic_range_db - reference.peak_db, "#9467bd"))
    return out


def _on_scale(levels: list[tuple[str, float, str]], bottom_db: float
              ) -> tuple[list[tuple[str, float, str]], str]:
    """The levels at or above ``bottom_db`` (drawn), and a note naming the others (a floor far
    under the pattern would squeeze the cuts into the top of the plot)."""
    shown = [lv for lv in levels if lv[1] >= bottom_db]
    below = [f"{label}: {-level:.0f} dB below the peak" for label, level, _ in levels
             if level < bottom_db]
    return shown, (f" ({'; '.join(below)}: off the scale)" if below else "")


def _cut_lines(ax: Any, plane: str, cuts: list[tuple[CutSeries, Cut]], co_polar: bool
               ) -> list[str]:
    """Draw each cut with, where it is co-polar, its -3 dB width (arrow 3 dB below the cut's
    maximum) and its beam axis (dotted); returns the notes for the title."""
    notes = []
    for s, cut in cuts:
        ax.plot(cut.angle_deg, cut.power_db, s.style, color=s.colour, ms=4, lw=1.3,
                label=s.label)
        if not co_polar:
            continue
        axis = peak_angle_deg(cut.angle_deg, cut.power_db)
        left, right = beam_edges_deg(cut.angle_deg, cut.power_db)
        if axis is not None:
            ax.axvline(axis, color=s.colour, ls=":", lw=1.0)
        if left is not None and right is not None:
            level = float(np.max(cut.power_db)) - HALF_POWER_DB
            ax.annotate("", xy=(left, level), xytext=(right, level),
                        arrowprops={"arrowstyle": "<->", "color": s.colour, "lw": 1.0})
        width = "n/a" if left is None or right is None else f"{fmt_deg(right - left)} deg"
        notes.append(f"{s.label}: axis {fmt_deg(axis)} deg, -3 dB width {width}")
    return notes


def _plane_title(plane: str, cuts: list[tuple[CutSeries, Cut]], dual: bool,
                 notes: list[str]) -> str:
    phi_cut = E_PLANE_PHI_DEG if plane == "E" else H_PLANE_PHI_DEG
    where = ", interpolated along phi" if any(c.interpolated for _, c in cuts) else ""
    if plane == "E":
        reading = "e_theta reading (co-polar)"
    elif dual:
        reading = "e_phi reading (co-polar)"
    else:
        reading = "e_theta reading: the cross-polar component here"
        notes = ["no -3 dB width: no co-polar reading (single polarization)"]
    return "\n".join([f"{plane}-plane: phi = {phi_cut:g} / {phi_cut + 180.0:g} deg",
                      f"{reading}{where}", *(notes or ["no data"])])


def cuts_figure(records: Sequence[PointRecord], ref: Mapping[int, float], radius_m: float,
                phi_records: Sequence[PointRecord] = (),
                phi_ref: Mapping[int, float] | None = None,
                floors: FloorLines = FloorLines()) -> Figure:
    """E-plane (phi = 0/180) and H-plane (phi = 90/270) cuts over -theta_max..theta_max in dB
    normalized to the sphere's peak, measured vs reference, with each co-polar cut's -3 dB
    width (arrow at 3 dB below the cut's maximum) and beam axis (dotted line), and the noise
    floor and the dynamic-range mask as lines. ``phi_records`` / ``phi_ref``: a
    dual-polarization scan's e_phi readings of this sphere and their reference, which the
    H-plane is then cut from; without them the H-plane shows the e_theta readings there, the
    cross-polar component, with no width."""
    fig = new_figure(11.0, 4.8)
    fig.subplots_adjust(left=0.075, right=0.985, bottom=0.19, top=0.78, wspace=0.1)  # as maps
    axes = fig.subplots(1, 2, sharey=True)
    theta_max = max((r.key[1] for r in records), default=90.0)
    series = cut_series(records, ref, phi_records, phi_ref)
    dual = bool(phi_records)
    cuts = {plane: _plane_cuts(series, plane) for plane in ("E", "H")}
    shown, off_scale = _on_scale(_floor_levels(series, floors), -2.0 * DYNAMIC_RANGE_DB)
    lowest = min([0.0] + [float(np.min(c.power_db)) for v in cuts.values() for _, c in v]
                 + [level for _, level, _ in shown])
    for ax, plane in zip(axes, ("E", "H")):
        notes = _cut_lines(ax, plane, cuts[plane], plane == "E" or dual)
        for label, level, colour in shown:
            ax.axhline(level, color=colour, ls="-." if "mask" in label else "--", lw=1.0,
                       label=label)
        ax.set_title(_plane_title(plane, cuts[plane], dual, notes), fontsize=9)
        phi_cut = E_PLANE_PHI_DEG if plane == "E" else H_PLANE_PHI_DEG
        ax.set_xlim(-theta_max, theta_max)
        ax.set_xlabel(f"theta (deg): + toward phi = {phi_cut:g}, - toward "
                      f"phi = {phi_cut + 180.0:g}")
        ax.axhline(0.0, color="k", lw=0.5)
        ax.grid(alpha=0.3)
    axes[0].set_ylabel("P_rx / peak of the sphere (dB)")
    axes[0].set_ylim(max(math.floor(lowest) - 2.0, -2.0 * DYNAMIC_RANGE_DB), 2.0)
    fig.suptitle(f"Principal-plane cuts, r = {radius_m * 100:g} cm{off_scale}", fontsize=11)
    handles, labels = axes[0].get_legend_handles_labels()
    if handles:
        fig.legend(handles, labels, loc="lower center", ncols=len(handles), fontsize=8)
    return fig


def polar_cuts_figure(records: Sequence[PointRecord], ref: Mapping[int, float],
                      radius_m: float, phi_records: Sequence[PointRecord] = (),
                      phi_ref: Mapping[int, float] | None = None,
                      floors: FloorLines = FloorLines()) -> Figure:
    """The E- and H-plane cuts on polar axes: theta as the angle (0 at the top, + toward phi =
    0 or 90 on the right), the power in dB below the sphere's peak as the radius, rings every
    10 dB, the noise floor as a circle (the same cuts as :func:`cuts_figure`)."""
    fig = new_figure(11.0, 4.0)
    series = cut_series(records, ref, phi_records, phi_ref)
    dual = bool(phi_records)
    cuts = {plane: _plane_cuts(series, plane) for plane in ("E", "H")}
    levels, off_scale = _on_scale(_floor_levels(series, floors), -POLAR_RANGE_MAX_DB)
    lowest = min([0.0] + [float(np.min(c.power_db)) for v in cuts.values() for _, c in v]
                 + [level for _, level, _ in levels])
    range_db = float(min(max(10.0 * math.ceil((-lowest + 1.0) / 10.0), 30.0),
                         POLAR_RANGE_MAX_DB))
    theta_max = max((r.key[1] for r in records), default=90.0)
    span = 90.0 if theta_max <= 90.0 else 180.0
    for k, plane in enumerate(("E", "H")):
        ax = fig.add_axes((0.03 + 0.49 * k, 0.02, 0.45, 0.90), projection="polar")
        ax.set_theta_zero_location("N")
        ax.set_theta_direction(-1)
        ax.set_thetamin(-span)
        ax.set_thetamax(span)
        for s, cut in cuts[plane]:
            ax.plot(np.radians(cut.angle_deg), np.clip(cut.power_db, -range_db, 0.0),
                    s.style, color=s.colour, ms=3, lw=1.3, label=s.label)
        ring = np.radians(np.linspace(-span, span, 181))
        for label, level, colour in levels:
            if level > -range_db:
                ax.plot(ring, np.full_like(ring, level), color=colour, lw=1.0,
                        ls="-." if "mask" in label else "--", label=label)
        ax.set_ylim(-range_db, 0.0)
        rings = np.arange(-range_db, 0.1, 10.0)
        ax.set_yticks(rings, [""] * len(rings))
        # The rings' labels up the boresight line, one above the other: the axis' own labels
        # would run along the sector's straight edge, crowded into each other.
        for level in rings[1:]:
            ax.text(np.radians(1.5), level, f"{level:g} dB", fontsize=7, ha="left",
                    va="bottom", bbox={"facecolor": "white", "edgecolor": "none",
                                       "alpha": 0.7, "pad": 0.5})
        ax.set_xticks(np.radians(np.arange(-span, span + 0.1, 30.0)))
        ax.tick_params(axis="x", labelsize=8)
        phi_cut = E_PLANE_PHI_DEG if plane == "E" else H_PLANE_PHI_DEG
        reading = ("e_theta (co-polar)" if plane == "E" else
                   "e_phi (co-polar)" if dual else "e_theta: the cross-polar component")
        # Above the half disc: the axes' own title would sit above the whole (empty) circle.
        fig.text(0.255 + 0.49 * k, 0.80, f"{plane}-plane, phi = {phi_cut:g} (right) / "
                 f"{phi_cut + 180.0:g} (left)\n{reading}", fontsize=9, ha="center",
                 va="bottom")
    fig.suptitle(f"Principal-plane cuts, dB below the sphere's peak (angle: theta), "
                 f"r = {radius_m * 100:g} cm{off_scale}", fontsize=11)
    handles, labels = fig.axes[0].get_legend_handles_labels()
    if handles:
        fig.legend(handles, labels, loc="lower center", ncols=len(handles), fontsize=8)
    return fig


def _total_by_index(records: Sequence[PointRecord], values: Mapping[int, float],
                    phi_records: Sequence[PointRecord], phi_values: Mapping[int, float]
                    ) -> dict[int, float]:
    """The power of both readings of a point together (summed in mW), by the e_theta
    record's index, where both have a value."""
    other = {r.key: phi_values[r.index] for r in phi_records if r.index in phi_values}
    return {r.index: total_power_dbm(values[r.index], other[r.key]) for r in records
            if r.index in values and r.key in other}


def _pattern_series(records: Sequence[PointRecord], ref: Mapping[int, float],
                    phi_records: Sequence[PointRecord], phi_ref: Mapping[int, float] | None
                    ) -> list[tuple[str, dict[int, float]]]:
    """Measured and reference power by index: the e_theta readings, or with e_phi readings
    the total of both."""
    series = [("measured", measured_by_index(records)), ("reference", reference_of(records, ref))]
    if not phi_records:
        return series
    others = (measured_by_index(phi_records), reference_of(phi_records, phi_ref))
    return [(label, _total_by_index(records, values, phi_records, other))
            for (label, values), other in zip(series, others)]


def pattern3d_figure(records: Sequence[PointRecord], ref: Mapping[int, float],
                     radius_m: float, phi_records: Sequence[PointRecord] = (),
                     phi_ref: Mapping[int, float] | None = None,
                     dynamic_range_db: float = DYNAMIC_RANGE_DB) -> Figure:
    """The sampled cap of the sphere as a surface whose distance from the origin is the pattern
    in dB normalized to its peak (0 dB at 1, ``-dynamic_range_db`` and below at the origin),
    coloured by the same dB; measured beside reference. z is the DUT's boresight. With a
    dual-polarization scan's e_phi readings (``phi_records``, ``phi_ref``) it is the total
    power (both readings summed in mW); else the e_theta component alone, and says so."""
    # Placed by hand: constrained layout would measure every 3-D tick label for as long again
    # as the drawing takes; these positions leave the labels room.
    fig = new_figure(11.0, 5.0)
    norm = Normalize(-dynamic_range_db, 0.0)
    cmap = colormaps["viridis"]
    what = ("total power, e_theta + e_phi readings" if phi_records else
            "e_theta reading only: one field component, not the total")
    for k, (label, values) in enumerate(_pattern_series(records, ref, phi_records, phi_ref),
                                        start=1):
        ax = fig.add_axes((0.02 + 0.44 * (k - 1), 0.03, 0.40, 0.80), projection=Axes3D.name)
        ax.set_title(f"{label}: {what}\n(dB below its peak)", fontsize=9)
        if not values:
            ax.set_axis_off()
            ax.text2D(0.5, 0.5, "no data", ha="center", va="center", transform=ax.transAxes)
            continue
        phis, thetas, z = grid_array(records, values)
        db = z - np.nanmax(z)
        # The first phi again at phi + 360 closes the surface around the boresight.
        phis = np.append(phis, phis[0] + 360.0)
        db = np.concatenate([db, db[:, :1]], axis=1)
        p, t = np.meshgrid(np.radians(phis), np.radians(thetas))
        rho = np.clip(1.0 + db / dynamic_range_db, 0.0, 1.0)
        x, y, zc = rho * np.sin(t) * np.cos(p), rho * np.sin(t) * np.sin(p), rho * np.cos(t)
        colours = cmap(norm(np.clip(db, -dynamic_range_db, 0.0)))
        if len(thetas) > 1:
            ax.plot_surface(x, y, zc, facecolors=colours, rstride=1, cstride=1, shade=False,
                            linewidth=0.3, edgecolor=(0.0, 0.0, 0.0, 0.25))
        else:  # a single ring is no surface
            ax.scatter(x.ravel(), y.ravel(), zc.ravel(), c=colours.reshape(-1, 4), s=12)
        # The cap's own extent, equal scales: the shape is the pattern's.
        half = max(float(np.sin(np.radians(thetas[-1]))), 0.1)
        ax.set_xlim(-half, half)
        ax.set_ylim(-half, half)
        ax.set_zlim(0.0, 1.0)
        ax.set_box_aspect((2.0 * half, 2.0 * half, 1.0), zoom=0.9)
        ticks = [-half, 0.0, half]
        ax.set_xticks(ticks, [f"{v:.1f}" for v in ticks])
        ax.set_yticks(ticks, [f"{v:.1f}" for v in ticks])
        ax.set_zticks([0.0, 0.5, 1.0])
        ax.set_xlabel("x (phi = 0)", fontsize=8)
        ax.set_ylabel("y (phi = 90)", fontsize=8)
        ax.set_zlabel("z (boresight)", fontsize=8)
        ax.tick_params(labelsize=7)
        ax.view_init(elev=28.0, azim=-60.0)
    fig.colorbar(ScalarMappable(norm=norm, cmap=cmap),
                 cax=fig.add_axes((0.91, 0.15, 0.015, 0.65)),
                 label=f"dB below the peak (radius 1 = 0 dB, 0 = -{dynamic_range_db:g} dB)")
    fig.suptitle(f"3-D pattern on the sampled cap, r = {radius_m * 100:g} cm"
                 + ("" if phi_records else " (single polarization)"), fontsize=11)
    return fig


def error_histogram_figure(errors: Sequence[float], metrics: ScanMetrics,
                           masked_errors: Sequence[float] | None = None) -> Figure:
    """Histogram of error_db = measured - reference over every radius; with
    ``masked_errors`` (the points above the dynamic-range mask) those drawn over it in a
    darker colour on the same bins, the statistics of both in the title."""
    fig = new_figure(6.4, 4.4)
    ax = fig.add_subplot()
    if not errors:
        no_data(ax, "no reference: no error to plot")
        fig.tight_layout()
        return fig
    bins = np.histogram_bin_edges(errors, bins=max(5, min(40, int(math.sqrt(len(errors))) * 2)))
    title = (f"Error histogram, all points: MAE {fmt_db(metrics.mae_db)} dB, "
             f"RMSE {fmt_db(metrics.rmse_db)} dB, n = {len(errors)}")
    ax.hist(errors, bins=bins, color="#aec7e8", edgecolor="white", label="all points")
    m = metrics.masked_errors
    if masked_errors is not None and m is not None:
        ax.hist(masked_errors, bins=bins, color="#1f77b4", edgecolor="white",
                label=f"within {metrics.dynamic_range_db:g} dB of the reference peak")
        title += (f"\nwithin {metrics.dynamic_range_db:g} dB of the peak: MAE "
                  f"{fmt_db(m.mae_db)} dB, RMSE {fmt_db(m.rmse_db)} dB, max |error| "
                  f"{fmt_db(m.max_abs_db)} dB, n = {m.n}")
        ax.legend(fontsize=8)
    ax.axvline(0.0, color="k", lw=0.8)
    ax.set_xlabel("error = measured - reference (dB)")
    ax.set_ylabel("points")
    ax.set_title(title, fontsize=9)
    fig.tight_layout()
    return fig
