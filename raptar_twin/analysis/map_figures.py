"""The report's figures over the scan grid: the executed grid by status, the theta-phi maps
(measured and reference on one colour scale, the error; a dual-polarization scan's co-polar,
cross-polar and cross-polar-ratio maps), and the map of what the scenario objects' RF roles
add. One builder per figure; each returns a ``Figure``."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from matplotlib.cm import ScalarMappable
from matplotlib.colors import Normalize
from matplotlib.figure import Figure

from raptar_twin.analysis.beam_series import measured_by_index
from raptar_twin.analysis.figure_canvas import (
    STATUS_COLOURS,
    grid_array,
    new_figure,
    no_data,
    sampled_limits,
)
from raptar_twin.records import PointRecord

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


@dataclass(frozen=True)
class MapScale:
    """Map panels that share one colour scale and its one colorbar: (title, value by scan
    index) each, drawn side by side."""

    cmap: str
    norm: Normalize
    label: str
    panels: tuple[tuple[str, Mapping[int, float]], ...]


def power_scale(label: str, panels: Sequence[tuple[str, Mapping[int, float]]]) -> MapScale:
    """One viridis scale over every panel's values: a measured map and its reference (or a
    co- and a cross-polar map) are read against the same colours."""
    values = [v for _, panel in panels for v in panel.values()]
    lo, hi = (min(values), max(values)) if values else (0.0, 1.0)
    return MapScale("viridis", Normalize(lo, hi if hi > lo else lo + 1e-3), label, tuple(panels))


def error_scale(label: str, title: str, values: Mapping[int, float]) -> MapScale:
    """A diverging scale symmetric about 0 dB."""
    finite = [abs(v) for v in values.values() if np.isfinite(v)]
    lim = max(max(finite, default=0.0), 1e-3)
    return MapScale("RdBu_r", Normalize(-lim, lim), label, ((title, values),))


def draw_map_row(fig: Figure, records: Sequence[PointRecord], scales: Sequence[MapScale]) -> None:
    """theta-phi maps (x: phi, y: theta) in one row, each scale's colorbar after its panels."""
    panels = sum(len(s.panels) for s in scales)
    # Fixed positions, not a layout engine: it would measure every label again at each save
    # (as long as the drawing takes). Between panels room for the theta labels, after each
    # colorbar for its label.
    left, right, gap, bar_pad, bar_w, bar_label = 0.045, 0.055, 0.045, 0.008, 0.011, 0.085
    width = (1.0 - left - right - (panels - len(scales)) * gap
             - len(scales) * (bar_pad + bar_w + bar_label) + bar_label) / panels
    x = left
    for scale in scales:
        mesh = None
        for k, (title, values) in enumerate(scale.panels):
            x += gap if k else 0.0
            ax = fig.add_axes((x, 0.12, width, 0.70))
            x += width
            ax.set_title(title, fontsize=9)
            if not values or not records:
                no_data(ax, "no data")
                continue
            mesh = _map_panel(ax, records, values, scale)
        cax = fig.add_axes((x + bar_pad, 0.12, bar_w, 0.70))
        x += bar_pad + bar_w + bar_label
        fig.colorbar(mesh if mesh is not None else ScalarMappable(scale.norm, scale.cmap),
                     cax=cax, label=scale.label)


def _map_panel(ax: Any, records: Sequence[PointRecord], values: Mapping[int, float],
               scale: MapScale) -> Any:
    phis, thetas, z = grid_array(records, values)
    if len(phis) > 1 and len(thetas) > 1:
        mesh = ax.pcolormesh(phis, thetas, np.ma.masked_invalid(z), shading="nearest",
                             cmap=scale.cmap, norm=scale.norm)
    else:  # a single ring or meridian cannot form a mesh
        pts = [r for r in records if r.index in values]
        mesh = ax.scatter([r.key[0] for r in pts], [r.key[1] for r in pts],
                          c=[values[r.index] for r in pts], cmap=scale.cmap, norm=scale.norm,
                          s=40)
    sampled_limits(ax, phis, thetas)
    ax.set_xlabel("phi (deg)")
    ax.set_ylabel("theta (deg)")
    return mesh


def maps_figure(records: Sequence[PointRecord], ref: Mapping[int, float],
                errors: Mapping[int, float], radius_m: float) -> Figure:
    """theta-phi maps of measured P_rx and its reference on one colour scale, and the error."""
    measured = measured_by_index(records)
    fig = new_figure(15.0, 4.4)
    draw_map_row(fig, records, [
        power_scale("P_rx (dBm)", [("measured P_rx (dBm)", measured),
                                   ("reference P_rx (dBm)", dict(ref))]),
        error_scale("error (dB)", "error = measured - reference (dB)", errors)])
    fig.suptitle(f"theta-phi maps, r = {radius_m * 100:g} cm")
    return fig


def polarization_maps_figure(records: Sequence[PointRecord], phi_records: Sequence[PointRecord],
                             radius_m: float) -> Figure:
    """A dual-polarization scan's theta-phi maps: the co-polar (e_theta) and the cross-polar
    (e_phi, the probe rolled 90 deg) readings on one colour scale, and the cross-polar ratio
    (co minus cross, dB) where both are valid."""
    co = measured_by_index(records)
    by_key = {r.key: r for r in phi_records if r.valid}
    cross = {r.index: float(by_key[r.key].power_dbm) for r in records  # type: ignore[arg-type]
             if r.key in by_key}
    ratio = {i: co[i] - cross[i] for i in co.keys() & cross.keys()}
    fig = new_figure(15.0, 4.4)
    draw_map_row(fig, records, [
        power_scale("P_rx (dBm)", [("co-polar: e_theta reading (dBm)", co),
                                   ("cross-polar: e_phi reading, probe rolled 90 deg (dBm)",
                                    cross)]),
        MapScale("cividis", _span(ratio), "co - cross (dB)",
                 (("cross-polar ratio: e_theta - e_phi (dB)", ratio),))])
    fig.suptitle(f"co- and cross-polar maps, r = {radius_m * 100:g} cm (e_theta is co-polar "
                 "along phi = 0 / 180, e_phi along phi = 90 / 270 for a DUT polarized along "
                 "phi = 0)", fontsize=10)
    return fig


def _span(values: Mapping[int, float]) -> Normalize:
    lo, hi = min(values.values(), default=0.0), max(values.values(), default=1.0)
    return Normalize(lo, hi if hi > lo else lo + 1e-3)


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
