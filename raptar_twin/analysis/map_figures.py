"""The report's figures over the scan grid: the executed grid by status, polar cuts of P_rx
over phi, the theta-phi maps of measured, reference and error, and the map of what the
scenario objects' RF roles add. One builder per figure; each returns a ``Figure``."""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np
from matplotlib.figure import Figure

from raptar_twin.analysis.figure_canvas import (
    MEASURED_COLOUR,
    REFERENCE_COLOUR,
    STATUS_COLOURS,
    grid_array,
    new_figure,
    no_data,
    sampled_limits,
)
from raptar_twin.records import PointRecord

#: The polar-cut figure shows at most this many theta rings unless told which.
MAX_CUTS = 4


def grid_status_figure(records: Sequence[PointRecord], radius_m: float) -> Figure:
    """Paper Fig. 7 analogue: phi as angle, theta as radius, one marker colour per status."""
    fig = new_figure(6.4, 5.0)
    # Placed by hand (as maps): room for the angle labels at 180 deg and the legend beside.
    ax = fig.add_axes((0.08, 0.07, 0.6, 0.78), projection="polar")
    for status, colour in STATUS_COLOURS.items():
        pts = [r for r in records if r.status == status]
        if pts:
            ax.scatter(np.radians([r.phi_deg for r in pts]), [r.theta_deg for r in pts],
                       c=colour, s=22, label=f"{status} ({len(pts)})", edgecolors="none")
    theta_max = max((r.theta_deg for r in records), default=90.0)
    ax.set_ylim(0.0, max(theta_max * 1.08, 1.0))
    ax.set_title(f"Executed grid, r = {radius_m * 100:g} cm (radial: theta, deg)")
    ax.legend(loc="upper left", bbox_to_anchor=(1.08, 1.0), fontsize=8)
    return fig


def _choose_cuts(thetas: Sequence[float], requested: Sequence[float] | None) -> list[float]:
    unique = sorted(set(thetas))
    if requested is not None:
        return [t for t in unique if any(abs(t - q) < 1e-6 for q in requested)]
    if len(unique) <= MAX_CUTS:
        return unique
    picks = np.linspace(0, len(unique) - 1, MAX_CUTS).round().astype(int)
    return [unique[i] for i in sorted(set(picks.tolist()))]


def polar_cuts_figure(records: Sequence[PointRecord], ref: Mapping[int, float], radius_m: float,
                      cut_thetas_deg: Sequence[float] | None = None) -> Figure:
    """Paper Fig. 8 analogue: P_rx (dBm, radial) over phi for a few theta rings."""
    valid = [r for r in records if r.valid]
    cuts = _choose_cuts([r.key[1] for r in valid], cut_thetas_deg)
    n = max(len(cuts), 1)
    fig = new_figure(4.2 * n, 4.6)
    if not cuts:
        no_data(fig.add_subplot(), "no valid measurements")
        return fig
    values = [float(r.power_dbm) for r in valid] + [ref[r.index] for r in valid
                                                     if r.index in ref]
    lo, hi = min(values), max(values)
    pad = max(0.1 * (hi - lo), 1.0)
    for k, theta in enumerate(cuts, start=1):
        ax = fig.add_subplot(1, n, k, projection="polar")
        ring = sorted((r for r in valid if r.key[1] == theta), key=lambda r: r.key[0])
        phi = np.radians([r.key[0] for r in ring])
        meas = np.array([float(r.power_dbm) for r in ring])  # type: ignore[arg-type]
        closed = len(ring) > 2
        ax.plot(np.append(phi, phi[0]) if closed else phi,
                np.append(meas, meas[0]) if closed else meas,
                "o-", color=MEASURED_COLOUR, ms=3, lw=1.2, label="measured")
        with_ref = [r for r in ring if r.index in ref]
        if with_ref:
            rphi = np.radians([r.key[0] for r in with_ref])
            rval = np.array([ref[r.index] for r in with_ref])
            closed_ref = len(with_ref) > 2
            ax.plot(np.append(rphi, rphi[0]) if closed_ref else rphi,
                    np.append(rval, rval[0]) if closed_ref else rval,
                    "--", color=REFERENCE_COLOUR, lw=1.2, label="reference")
        ax.set_ylim(lo - pad, hi + pad)
        ax.set_title(f"theta = {theta:g} deg", fontsize=10)
        ax.tick_params(labelsize=7)
        if k == 1:
            handles, labels = ax.get_legend_handles_labels()
    fig.suptitle(f"P_rx (dBm) vs phi, r = {radius_m * 100:g} cm")
    fig.tight_layout(rect=(0.0, 0.0, 1.0, 0.93))
    fig.legend(handles, labels, loc="upper right", fontsize=8)
    return fig


def maps_figure(records: Sequence[PointRecord], ref: Mapping[int, float],
                errors: Mapping[int, float], radius_m: float) -> Figure:
    """theta-phi maps (x: phi, y: theta) of measured P_rx, reference and error."""
    measured = {r.index: float(r.power_dbm) for r in records if r.valid}  # type: ignore[arg-type]
    fig = new_figure(15.0, 4.4)
    # Fixed margins, not a layout engine: it would measure every label again at each save (as
    # long as the drawing takes); these leave the tick labels and colorbars room.
    fig.subplots_adjust(left=0.045, right=0.975, bottom=0.12, top=0.85, wspace=0.28)
    panels = [("measured P_rx (dBm)", measured, "viridis"),
              ("reference P_rx (dBm)", ref, "viridis"),
              ("error = measured - reference (dB)", errors, "RdBu_r")]
    power_values = list(measured.values()) + [ref[i] for i in ref]
    for k, (title, values, cmap) in enumerate(panels, start=1):
        ax = fig.add_subplot(1, 3, k)
        if not values or not records:
            no_data(ax, "no data" if k == 1 else "no reference")
            ax.set_title(title, fontsize=10)
            continue
        phis, thetas, z = grid_array(records, values)
        if cmap == "RdBu_r":
            lim = max(float(np.nanmax(np.abs(z))), 1e-3)
            vmin, vmax = -lim, lim
        else:
            vmin, vmax = min(power_values), max(power_values)
        if len(phis) > 1 and len(thetas) > 1:
            mesh = ax.pcolormesh(phis, thetas, np.ma.masked_invalid(z), shading="nearest",
                                 cmap=cmap, vmin=vmin, vmax=vmax)
        else:  # a single ring or meridian cannot form a mesh
            pts = [r for r in records if r.index in values]
            mesh = ax.scatter([r.key[0] for r in pts], [r.key[1] for r in pts],
                              c=[values[r.index] for r in pts], cmap=cmap, vmin=vmin,
                              vmax=vmax, s=40)
        fig.colorbar(mesh, ax=ax)
        sampled_limits(ax, phis, thetas)
        ax.set_xlabel("phi (deg)")
        ax.set_ylabel("theta (deg)")
        ax.set_title(title, fontsize=10)
    fig.suptitle(f"theta-phi maps, r = {radius_m * 100:g} cm")
    return fig


def object_effect_figure(records: Sequence[PointRecord], effect_db: Mapping[int, float],
                         radius_m: float, names: Sequence[str]) -> Figure:
    """theta-phi map of what the scenario objects' RF roles add: the noise-free twin with them
    minus without them, at the nominal probe poses (dB)."""
    fig = new_figure(6.0, 4.4)
    ax = fig.add_subplot(1, 1, 1)
    phis, thetas, z = grid_array(records, effect_db)
    lim = max(float(np.nanmax(np.abs(z))) if np.isfinite(z).any() else 0.0, 1e-3)
    if len(phis) > 1 and len(thetas) > 1:
        mesh = ax.pcolormesh(phis, thetas, np.ma.masked_invalid(z), shading="nearest",
                             cmap="RdBu_r", vmin=-lim, vmax=lim)
    else:
        pts = [r for r in records if r.index in effect_db]
        mesh = ax.scatter([r.key[0] for r in pts], [r.key[1] for r in pts],
                          c=[effect_db[r.index] for r in pts], cmap="RdBu_r", vmin=-lim,
                          vmax=lim, s=40)
    fig.colorbar(mesh, ax=ax)
    sampled_limits(ax, phis, thetas)
    ax.set_xlabel("phi (deg)")
    ax.set_ylabel("theta (deg)")
    ax.set_title(f"with - without RF roles of {', '.join(names)} (dB), r = {radius_m * 100:g} cm",
                 fontsize=9)
    fig.tight_layout()
    return fig
