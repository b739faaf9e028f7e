"""The report's antenna-pattern figures: the E- and H-plane cuts with their -3 dB widths, the
3-D view of the sampled cap, and the error histogram. One builder per figure."""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence

import numpy as np
from matplotlib import colormaps
from matplotlib.cm import ScalarMappable
from matplotlib.colors import Normalize
from matplotlib.figure import Figure
from mpl_toolkits.mplot3d import Axes3D

from raptar_twin.analysis.beam_series import cut_series, measured_by_index, reference_of
from raptar_twin.analysis.cuts import (
    E_PLANE_PHI_DEG,
    H_PLANE_PHI_DEG,
    HALF_POWER_DB,
    beam_edges_deg,
    peak_angle_deg,
    principal_cut,
)
from raptar_twin.analysis.figure_canvas import DYNAMIC_RANGE_DB, grid_array, new_figure, no_data
from raptar_twin.analysis.metrics import ScanMetrics
from raptar_twin.analysis.number_format import fmt_db, fmt_deg
from raptar_twin.records import PointRecord


def cuts_figure(records: Sequence[PointRecord], ref: Mapping[int, float], radius_m: float,
                phi_records: Sequence[PointRecord] = (),
                phi_ref: Mapping[int, float] | None = None) -> Figure:
    """E-plane (phi = 0/180) and H-plane (phi = 90/270) cuts over -theta_max..theta_max in dB
    normalized to the sphere's peak, measured vs reference, with each cut's -3 dB width (arrow
    at 3 dB below the cut's maximum) and peak angle (dotted line) marked. ``phi_records`` /
    ``phi_ref``: a dual-polarization scan's e_phi readings of this sphere and their reference,
    which the H-plane is then cut from."""
    fig = new_figure(11.0, 4.8)
    fig.subplots_adjust(left=0.075, right=0.985, bottom=0.19, top=0.78, wspace=0.1)  # as maps
    axes = fig.subplots(1, 2, sharey=True)
    theta_max = max((r.key[1] for r in records), default=90.0)
    series = cut_series(records, ref, phi_records, phi_ref)
    readings = {"E": "e_theta reading",
                "H": "e_phi reading" if phi_records else "e_theta reading (cross-polar here)"}
    lowest = 0.0
    for ax, (plane, phi_cut) in zip(axes, (("E", E_PLANE_PHI_DEG), ("H", H_PLANE_PHI_DEG))):
        notes, interpolated = [], False
        for s in series:
            samples = s.e_plane if plane == "E" else s.h_plane
            if not samples or s.peak_db is None:
                continue
            phi, theta, power = (np.array(c) for c in zip(*samples))
            cut = principal_cut(phi, theta, power - s.peak_db, phi_cut)
            if not len(cut):
                continue
            interpolated |= cut.interpolated
            ax.plot(cut.angle_deg, cut.power_db, s.style, color=s.colour, ms=4, lw=1.3,
                    label=s.label)
            lowest = min(lowest, float(np.min(cut.power_db)))
            peak = peak_angle_deg(cut.angle_deg, cut.power_db)
            left, right = beam_edges_deg(cut.angle_deg, cut.power_db)
            if peak is not None:
                ax.axvline(peak, color=s.colour, ls=":", lw=1.0)
            if left is not None and right is not None:
                level = float(np.max(cut.power_db)) - HALF_POWER_DB
                ax.annotate("", xy=(left, level), xytext=(right, level),
                            arrowprops={"arrowstyle": "<->", "color": s.colour, "lw": 1.0})
            width = "n/a" if left is None or right is None else f"{fmt_deg(right - left)} deg"
            notes.append(f"{s.label}: peak {fmt_deg(peak)} deg, -3 dB width {width}")
        where = ", interpolated along phi" if interpolated else ""
        ax.set_title("\n".join([f"{plane}-plane: phi = {phi_cut:g} / {phi_cut + 180.0:g} deg",
                                f"{readings[plane]}{where}", *(notes or ["no data"])]),
                     fontsize=9)
        ax.set_xlim(-theta_max, theta_max)
        ax.set_xlabel(f"theta (deg): + toward phi = {phi_cut:g}, - toward "
                      f"phi = {phi_cut + 180.0:g}")
        ax.axhline(0.0, color="k", lw=0.5)
        ax.grid(alpha=0.3)
    axes[0].set_ylabel("P_rx / peak of the sphere (dB)")
    axes[0].set_ylim(max(math.floor(lowest) - 2.0, -2.0 * DYNAMIC_RANGE_DB), 2.0)
    fig.suptitle(f"Principal-plane cuts, r = {radius_m * 100:g} cm", fontsize=11)
    handles, labels = axes[0].get_legend_handles_labels()
    if handles:
        fig.legend(handles, labels, loc="lower center", ncols=len(handles), fontsize=9)
    return fig


def pattern3d_figure(records: Sequence[PointRecord], ref: Mapping[int, float],
                     radius_m: float, dynamic_range_db: float = DYNAMIC_RANGE_DB) -> Figure:
    """The sampled cap of the sphere as a surface whose distance from the origin is the pattern
    in dB normalized to its peak (0 dB at 1, ``-dynamic_range_db`` and below at the origin),
    coloured by the same dB; measured beside reference. z is the DUT's boresight."""
    # Placed by hand: constrained layout would measure every 3-D tick label for as long again
    # as the drawing takes; these positions leave the labels room.
    fig = new_figure(11.0, 5.0)
    norm = Normalize(-dynamic_range_db, 0.0)
    cmap = colormaps["viridis"]
    series = (("measured", measured_by_index(records)), ("reference", reference_of(records, ref)))
    for k, (label, values) in enumerate(series, start=1):
        ax = fig.add_axes((0.02 + 0.44 * (k - 1), 0.03, 0.40, 0.82), projection=Axes3D.name)
        ax.set_title(f"{label} (dB below its peak)", fontsize=10)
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
    fig.suptitle(f"3-D pattern on the sampled cap, r = {radius_m * 100:g} cm", fontsize=11)
    return fig


def error_histogram_figure(errors: Sequence[float], metrics: ScanMetrics) -> Figure:
    """Histogram of error_db = measured - reference over every radius."""
    fig = new_figure(6.0, 4.2)
    ax = fig.add_subplot()
    if not errors:
        no_data(ax, "no reference: no error to plot")
    else:
        bins = max(5, min(40, int(math.sqrt(len(errors))) * 2))
        ax.hist(errors, bins=bins, color="#1f77b4", edgecolor="white")
        ax.axvline(0.0, color="k", lw=0.8)
        ax.set_xlabel("error = measured - reference (dB)")
        ax.set_ylabel("points")
        ax.set_title(f"Error histogram: MAE {fmt_db(metrics.mae_db)} dB, "
                     f"RMSE {fmt_db(metrics.rmse_db)} dB, n = {len(errors)}", fontsize=10)
    fig.tight_layout()
    return fig
