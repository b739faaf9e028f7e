"""Run report: PNG plots (paper Figs. 7-8 analogues) and report.md with Table V/VI/VII rows.

Pure and headless: builds matplotlib ``Figure`` objects on the Agg canvas directly (no pyplot,
no global backend switch), so it runs in CI and never opens a window. Figures are saved at 150
dpi and lay themselves out so that no label or legend falls outside them. Every file is written
atomically. Plot files (per radius ``r``; the ``_r<mm>mm`` suffix appears only when the run
holds more than one radius):

- ``plots/grid_status[_rXXmm].png``  executed grid, phi/theta polar scatter coloured by status
- ``plots/polar_cuts[_rXXmm].png``   measured vs reference P_rx over phi at chosen theta rings
- ``plots/maps[_rXXmm].png``         theta-phi maps of measured, reference and error
- ``plots/cuts[_rXXmm].png``         E- and H-plane cuts in dB below the peak, -3 dB widths
- ``plots/pattern3d[_rXXmm].png``    3-D view of the sampled pattern (dB below the peak)
- ``plots/error_histogram.png``      histogram of error_db = measured - reference (all radii)

``plots/figures.json`` records, per plot file, a digest of what it was drawn from (the data, the
options, the drawing code and matplotlib's version) and of the PNG written: a later
:func:`write_report` on the same run directory draws only the plots whose inputs changed (or
whose file is missing or was altered) and keeps the others as they are.
"""

from __future__ import annotations

import functools
import hashlib
import io
import json
import math
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import matplotlib
import numpy as np
from matplotlib import colormaps
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.cm import ScalarMappable
from matplotlib.colors import Normalize
from matplotlib.figure import Figure
from mpl_toolkits.mplot3d import Axes3D

from raptar_twin.analysis.convergence import (
    CONVERGENCE_DPI,
    CONVERGENCE_PLOT,
    RadiusConvergence,
    convergence_figure,
)
from raptar_twin.analysis.cuts import (
    E_PLANE_PHI_DEG,
    H_PLANE_PHI_DEG,
    HALF_POWER_DB,
    BeamComparison,
    ShellSamples,
    beam_edges_deg,
    compare_beams,
    peak_angle_deg,
    principal_cut,
)
from raptar_twin.analysis.metrics import (
    Reference,
    RepeatComparison,
    ScanMetrics,
    errors_by_index,
    resolve_reference,
)
from raptar_twin.analysis.polarization import PolarizationSummary, polarization_section
from raptar_twin.files import write_bytes_atomic, write_text_atomic
from raptar_twin.records import (
    Completeness,
    PointRecord,
    check_completeness,
    latest_by_index,
)

REPORT_NAME = "report.md"
PLOTS_DIR = "plots"
FIGURES_MANIFEST = "figures.json"  # in PLOTS_DIR: what each plot was drawn from (module doc)
#: Status colours (colour-blind-safe-ish: green / orange / red / purple).
STATUS_COLOURS: dict[str, str] = {"measured": "#2ca02c", "invalid": "#ff7f0e",
                                  "unreachable": "#d62728", "fault": "#9467bd"}
MAX_CUTS = 4
MEASURED_COLOUR = "#1f77b4"
REFERENCE_COLOUR = "#d62728"
#: The 3-D view maps this many dB below the peak to its centre; the cuts show about as much.
DYNAMIC_RANGE_DB = 30.0
#: A map labels at most this many of its sampled angles per axis.
MAX_ANGLE_TICKS = 10
#: The probe readings the cuts name: E-field along e_theta (every scan), along e_phi (the
#: second polarization of a dual-polarization scan).
CO_READING, PHI_READING = "theta", "phi"
_DPI = 150


# --------------------------------------------------------------------------------------------
# Number formatting (report.md; tests use the same helpers)


def fmt_db(value: float | None) -> str:
    """dB / dBm values: two decimals, 'n/a' when undefined."""
    return "n/a" if value is None or not math.isfinite(value) else f"{value:.2f}"


def fmt_rho(value: float | None) -> str:
    """Correlation: three decimals (paper style 0.988)."""
    return "n/a" if value is None or not math.isfinite(value) else f"{value:.3f}"


def fmt_num(value: float | None, digits: int = 1) -> str:
    """Fixed decimals, never "-0.0" (a value a hair below zero shows as zero)."""
    if value is None or not math.isfinite(value):
        return "n/a"
    return f"{round(value, digits) + 0.0:.{digits}f}"


def fmt_deg(value: float | None) -> str:
    """Angles: one decimal (a peak a hair off boresight is at 0.0 deg)."""
    return fmt_num(value)


# --------------------------------------------------------------------------------------------
# Plot helpers


def _new_figure(width_in: float, height_in: float, layout: str | None = None) -> Figure:
    fig = Figure(figsize=(width_in, height_in), dpi=_DPI, layout=layout)
    FigureCanvasAgg(fig)
    return fig


def _save(fig: Figure, path: Path, dpi: int = _DPI) -> Path:
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=dpi)
    return write_bytes_atomic(path, buf.getvalue())


def _radius_groups(records: Sequence[PointRecord]) -> dict[float, list[PointRecord]]:
    groups: dict[float, list[PointRecord]] = {}
    for r in records:
        groups.setdefault(r.key[2], []).append(r)
    return dict(sorted(groups.items()))


def _suffix(radius_m: float, multi: bool) -> str:
    return f"_r{radius_m * 1000:g}mm" if multi else ""


def _no_data(ax: Any, text: str) -> None:
    ax.text(0.5, 0.5, text, ha="center", va="center", transform=ax.transAxes)
    ax.set_xticks([])
    ax.set_yticks([])


def grid_status_figure(records: Sequence[PointRecord], radius_m: float) -> Figure:
    """Paper Fig. 7 analogue: phi as angle, theta as radius, one marker colour per status."""
    fig = _new_figure(6.4, 5.0)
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
    fig = _new_figure(4.2 * n, 4.6)
    if not cuts:
        _no_data(fig.add_subplot(), "no valid measurements")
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
                "o-", color="#1f77b4", ms=3, lw=1.2, label="measured")
        with_ref = [r for r in ring if r.index in ref]
        if with_ref:
            rphi = np.radians([r.key[0] for r in with_ref])
            rval = np.array([ref[r.index] for r in with_ref])
            closed_ref = len(with_ref) > 2
            ax.plot(np.append(rphi, rphi[0]) if closed_ref else rphi,
                    np.append(rval, rval[0]) if closed_ref else rval,
                    "--", color="#d62728", lw=1.2, label="reference")
        ax.set_ylim(lo - pad, hi + pad)
        ax.set_title(f"theta = {theta:g} deg", fontsize=10)
        ax.tick_params(labelsize=7)
        if k == 1:
            handles, labels = ax.get_legend_handles_labels()
    fig.suptitle(f"P_rx (dBm) vs phi, r = {radius_m * 100:g} cm")
    fig.tight_layout(rect=(0.0, 0.0, 1.0, 0.93))
    fig.legend(handles, labels, loc="upper right", fontsize=8)
    return fig


def _grid_array(records: Sequence[PointRecord], value_by_index: Mapping[int, float]
                ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    phis = sorted({r.key[0] for r in records})
    thetas = sorted({r.key[1] for r in records})
    z = np.full((len(thetas), len(phis)), np.nan)
    ti = {t: i for i, t in enumerate(thetas)}
    pi = {p: i for i, p in enumerate(phis)}
    for r in records:
        if r.index in value_by_index:
            z[ti[r.key[1]], pi[r.key[0]]] = value_by_index[r.index]
    return np.array(phis), np.array(thetas), z


def maps_figure(records: Sequence[PointRecord], ref: Mapping[int, float],
                errors: Mapping[int, float], radius_m: float) -> Figure:
    """theta-phi maps (x: phi, y: theta) of measured P_rx, reference and error."""
    measured = {r.index: float(r.power_dbm) for r in records if r.valid}  # type: ignore[arg-type]
    fig = _new_figure(15.0, 4.4)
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
            _no_data(ax, "no data" if k == 1 else "no reference")
            ax.set_title(title, fontsize=10)
            continue
        phis, thetas, z = _grid_array(records, values)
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
        _sampled_limits(ax, phis, thetas)
        ax.set_xlabel("phi (deg)")
        ax.set_ylabel("theta (deg)")
        ax.set_title(title, fontsize=10)
    fig.suptitle(f"theta-phi maps, r = {radius_m * 100:g} cm")
    return fig


def _sampled_limits(ax: Any, phis: np.ndarray, thetas: np.ndarray) -> None:
    """Axes from the first to the last sampled angle (a mesh's edge cells would otherwise
    widen them by half a step, e.g. to theta = -10 deg)."""
    if len(phis) > 1:
        ax.set_xlim(float(phis[0]), float(phis[-1]))
        ax.set_xticks(phis[::math.ceil(len(phis) / MAX_ANGLE_TICKS)])
    if len(thetas) > 1:
        ax.set_ylim(float(thetas[0]), float(thetas[-1]))
        ax.set_yticks(thetas[::math.ceil(len(thetas) / MAX_ANGLE_TICKS)])


def _samples(records: Sequence[PointRecord], values: Mapping[int, float]
             ) -> list[tuple[float, float, float]]:
    """(phi_deg, theta_deg, value) of the records that have a value."""
    return [(r.key[0], r.key[1], float(values[r.index])) for r in records if r.index in values]


def _measured_by_index(records: Sequence[PointRecord]) -> dict[int, float]:
    return {r.index: float(r.power_dbm) for r in records if r.valid}  # type: ignore[arg-type]


def _reference_of(records: Sequence[PointRecord], ref: Mapping[int, float] | None
                  ) -> dict[int, float]:
    return {r.index: ref[r.index] for r in records if ref and r.index in ref}


@dataclass(frozen=True)
class _Series:
    """The measured pattern or the reference of one sphere, as the cuts read it."""

    label: str
    colour: str
    style: str
    peak_db: float | None  # the largest value over both readings: the cuts' 0 dB
    e_plane: list[tuple[float, float, float]]
    h_plane: list[tuple[float, float, float]]


def _cut_series(records: Sequence[PointRecord], ref: Mapping[int, float],
                phi_records: Sequence[PointRecord], phi_ref: Mapping[int, float] | None
                ) -> list[_Series]:
    """Measured and reference samples for the E-plane (the e_theta readings) and the H-plane
    (the e_phi readings when there are any: for a DUT polarized along phi = 0 the co-polar field
    lies along e_phi there; else the e_theta readings, its cross-polar component)."""
    out = []
    for label, colour, style, values, h_values in (
            ("measured", MEASURED_COLOUR, "o-", _measured_by_index(records),
             _measured_by_index(phi_records)),
            ("reference", REFERENCE_COLOUR, "--", _reference_of(records, ref),
             _reference_of(phi_records, phi_ref))):
        e = _samples(records, values)
        h = _samples(phi_records, h_values) if phi_records else e
        peak = max((v for _, _, v in (*e, *h)), default=None)
        out.append(_Series(label, colour, style, peak, e, h))
    return out


def cuts_figure(records: Sequence[PointRecord], ref: Mapping[int, float], radius_m: float,
                phi_records: Sequence[PointRecord] = (),
                phi_ref: Mapping[int, float] | None = None) -> Figure:
    """E-plane (phi = 0/180) and H-plane (phi = 90/270) cuts over -theta_max..theta_max in dB
    normalized to the sphere's peak, measured vs reference, with each cut's -3 dB width (arrow
    at 3 dB below the cut's maximum) and peak angle (dotted line) marked. ``phi_records`` /
    ``phi_ref``: a dual-polarization scan's e_phi readings of this sphere and their reference,
    which the H-plane is then cut from."""
    fig = _new_figure(11.0, 4.8)
    fig.subplots_adjust(left=0.075, right=0.985, bottom=0.19, top=0.78, wspace=0.1)  # as maps
    axes = fig.subplots(1, 2, sharey=True)
    theta_max = max((r.key[1] for r in records), default=90.0)
    series = _cut_series(records, ref, phi_records, phi_ref)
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
    fig = _new_figure(11.0, 5.0)
    norm = Normalize(-dynamic_range_db, 0.0)
    cmap = colormaps["viridis"]
    series = (("measured", _measured_by_index(records)), ("reference", _reference_of(records, ref)))
    for k, (label, values) in enumerate(series, start=1):
        ax = fig.add_axes((0.02 + 0.44 * (k - 1), 0.03, 0.40, 0.82), projection=Axes3D.name)
        ax.set_title(f"{label} (dB below its peak)", fontsize=10)
        if not values:
            ax.set_axis_off()
            ax.text2D(0.5, 0.5, "no data", ha="center", va="center", transform=ax.transAxes)
            continue
        phis, thetas, z = _grid_array(records, values)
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


def object_effect_figure(records: Sequence[PointRecord], effect_db: Mapping[int, float],
                         radius_m: float, names: Sequence[str]) -> Figure:
    """theta-phi map of what the scenario objects' RF roles add: the noise-free twin with them
    minus without them, at the nominal probe poses (dB)."""
    fig = _new_figure(6.0, 4.4)
    ax = fig.add_subplot(1, 1, 1)
    phis, thetas, z = _grid_array(records, effect_db)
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
    _sampled_limits(ax, phis, thetas)
    ax.set_xlabel("phi (deg)")
    ax.set_ylabel("theta (deg)")
    ax.set_title(f"with - without RF roles of {', '.join(names)} (dB), r = {radius_m * 100:g} cm",
                 fontsize=9)
    fig.tight_layout()
    return fig


def _object_effect_section(effect: ObjectEffect | None) -> list[str]:
    if effect is None or not effect.effect_db:
        return []
    values = sorted(effect.effect_db.values())
    return ["", "## RF roles of the scenario's objects", "",
            f"The twin with minus without the RF roles of {_escape(', '.join(effect.names))} "
            "(noise-free, nominal probe poses; `rf_objects*.png`): min "
            f"{fmt_db(values[0])}, median {fmt_db(float(np.median(values)))}, max "
            f"{fmt_db(values[-1])}, mean |difference| "
            f"{fmt_db(float(np.mean(np.abs(values))))}."]


@dataclass(frozen=True)
class ObjectEffect:
    """What the objects' RF roles change: dB per scan index (with minus without) and their names."""

    names: tuple[str, ...]
    effect_db: Mapping[int, float]


def error_histogram_figure(errors: Sequence[float], metrics: ScanMetrics) -> Figure:
    """Histogram of error_db = measured - reference over every radius."""
    fig = _new_figure(6.0, 4.2)
    ax = fig.add_subplot()
    if not errors:
        _no_data(ax, "no reference: no error to plot")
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


# --------------------------------------------------------------------------------------------
# report.md


def _table(header: Sequence[str], rows: Iterable[Sequence[str]]) -> list[str]:
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    lines += ["| " + " | ".join(row) + " |" for row in rows]
    return lines


def _meta_rows(meta: Mapping[str, Any]) -> list[tuple[str, str]]:
    """Scalar meta entries, and one level of small dicts (e.g. versions); the rest by name."""
    rows: list[tuple[str, str]] = []
    for key in sorted(meta):
        value = meta[key]
        if isinstance(value, (str, int, float, bool)) or value is None:
            rows.append((key, str(value)))
        elif isinstance(value, Mapping) and len(value) <= 12 and all(
                isinstance(v, (str, int, float, bool)) or v is None for v in value.values()):
            rows += [(f"{key}.{k}", str(v)) for k, v in sorted(value.items())]
        else:
            rows.append((key, "(see meta.json)"))
    return rows


def _escape(text: str) -> str:
    return text.replace("|", "\\|").replace("\n", " ")


def _faults_section(faults: Sequence[PointRecord]) -> list[str]:
    if not faults:
        return ["", "## Faults", "", "None: no point needed a recovery or a second attempt."]
    retried = {r.index for r in faults}
    lines = ["", "## Faults", "",
             f"{len(faults)} faults at {len(retried)} points; every point after a fault was "
             "tried again (after recovery, or in a resumed run).", ""]
    return lines + _table(["point", "phi (deg)", "theta (deg)", "lab time (s)", "what happened"],
                          [[str(r.index), f"{r.phi_deg:g}", f"{r.theta_deg:g}",
                            fmt_num(r.lab_time_s), _escape(r.reason or "")] for r in faults])


def _refinement_section(added: Sequence[PointRecord], base_points: int | None) -> list[str]:
    if base_points is None:
        return []
    lines = ["", "## Refinement", "",
             f"{len(added)} points added after the {base_points}-point grid, in the order "
             "measured, each where the measured pattern was least well predicted by its "
             "neighbours:", ""]
    return lines + _table(["index", "phi (deg)", "theta (deg)", "radius (m)", "status",
                           "P_rx (dBm)"],
                          [[str(r.index), fmt_num(r.phi_deg), fmt_num(r.theta_deg),
                            fmt_num(r.radius_m, 3), r.status, fmt_num(r.power_dbm)]
                           for r in added])


def _reference_lines(source: Mapping[str, Any] | None) -> list[str]:
    if source is None:
        return []
    return [f"Reference: `{_escape(str(source['file']))}`, {_escape(str(source['description']))} "
            f"(type `{source['type']}`).", ""]


def _convergence_section(convergence: RadiusConvergence | None) -> list[str]:
    """Adjacent-radius changes of the peak-normalized distribution and the convergence radius."""
    if convergence is None:
        return []
    radius = convergence.convergence_radius_m
    verdict = (f"Converged from r = {radius * 100:g} cm: every further step changes the "
               if radius is not None else
               "Not converged within the measured radii: the last step already changes the ")
    lines = ["", "## Radius convergence", "",
             verdict + "peak-normalized angular distribution by an MAE below "
             f"{convergence.threshold_db:g} dB (common directions of the two radii, each "
             f"normalized to its peak over them; `{CONVERGENCE_PLOT}`).", ""]
    return lines + _table(
        ["from r (cm)", "to r (cm)", "common directions", "MAE (dB)", "max (dB)", "below"],
        [[f"{st.radius_from_m * 100:g}", f"{st.radius_to_m * 100:g}", str(st.directions),
          fmt_db(st.mae_db), fmt_db(st.max_db),
          "yes" if st.below(convergence.threshold_db) else "no"] for st in convergence.steps])


@dataclass(frozen=True)
class MeasurementSettings:
    """How the analyzer measured and what the scenario is, for the report."""

    description: str
    center_freq_hz: float
    span_hz: float
    rbw_hz: float
    vbw_hz: float
    sweep_points: int
    dwell: str  # "fixed" or "adaptive"
    dwell_s: float
    dwell_min_s: float
    dwell_max_s: float
    dut_freq_hz: float

    @classmethod
    def of(cls, scenario: Any) -> MeasurementSettings:
        """From a :class:`~raptar_twin.scenario.spec.Scenario`."""
        a = scenario.acquisition
        return cls(scenario.description, a.center_freq_hz, a.span_hz, a.rbw_hz, a.vbw_hz,
                   a.sweep_points, a.dwell, a.dwell_s, a.dwell_min_s, a.dwell_max_s,
                   scenario.rf.freq_hz)


def fmt_hz(value: float) -> str:
    """A frequency in the largest unit that keeps it at 1 or more (60.5 GHz, 20 MHz, 1 kHz)."""
    for unit, scale in (("GHz", 1e9), ("MHz", 1e6), ("kHz", 1e3)):
        if abs(value) >= scale:
            return f"{value / scale:g} {unit}"
    return f"{value:g} Hz"


def _settings_section(settings: MeasurementSettings | None) -> list[str]:
    if settings is None:
        return []
    s = settings
    dwell = (f"adaptive, {s.dwell_min_s:g}-{s.dwell_max_s:g} s per point" if s.dwell == "adaptive"
             else f"{s.dwell_s:g} s per point")
    rows = [["centre frequency", fmt_hz(s.center_freq_hz)], ["span", fmt_hz(s.span_hz)],
            ["RBW", fmt_hz(s.rbw_hz)], ["VBW", fmt_hz(s.vbw_hz)],
            ["sweep points", str(s.sweep_points)], ["dwell", dwell],
            ["DUT frequency", fmt_hz(s.dut_freq_hz)]]
    lines = ["## Measurement settings", ""]
    if s.description:
        lines += [_escape(s.description), ""]
    return lines + _table(["setting", "value"], rows) + [""]


def beam_comparisons(records: Iterable[PointRecord], reference: Reference | None,
                     phi_reference: Mapping[int, float] | None = None
                     ) -> tuple[BeamComparison, ...]:
    """Per radius, the measured beam (valid points) against the reference's on the same
    points: peak direction and E-/H-plane -3 dB widths (see :mod:`raptar_twin.analysis.cuts`).
    A dual-polarization scan's H-plane comes from its e_phi readings, against
    ``phi_reference`` (by scan index)."""
    records = list(records)
    latest, phi_groups = _co_and_phi_groups(records)
    ref = resolve_reference(latest, reference)
    shells = {}
    for radius, group in _radius_groups(latest).items():
        cut = _cut_series(group, ref, phi_groups.get(radius, []), phi_reference)
        measured, reference_series = cut
        other = radius in phi_groups
        shells[radius] = ShellSamples(measured.e_plane, reference_series.e_plane,
                                      measured.h_plane if other else (),
                                      reference_series.h_plane if other else ())
    return compare_beams(shells, PHI_READING if phi_groups else CO_READING)


def _co_and_phi_groups(records: Sequence[PointRecord]
                       ) -> tuple[list[PointRecord], dict[float, list[PointRecord]]]:
    """The effective e_theta records (scan order) and the e_phi ones per radius (none for a
    single-polarization scan)."""
    latest = [r for _, r in sorted(latest_by_index(records).items())]
    phi = [r for _, r in sorted(latest_by_index(records, PHI_READING).items())]
    return latest, _radius_groups(phi)


def _beam_section(beams: Sequence[BeamComparison]) -> list[str]:
    if not beams:
        return []

    def direction(summary: Any) -> str:
        if summary is None or summary.refined_peak_theta_deg is None:
            return "n/a"
        return (f"({fmt_deg(summary.refined_peak_phi_deg)}, "
                f"{fmt_deg(summary.refined_peak_theta_deg)})")

    def width(summary: Any, plane: str) -> str:
        return "n/a" if summary is None else fmt_deg(getattr(summary, f"{plane}_beamwidth_deg"))

    lines = ["", "## Beam: peak direction and -3 dB widths", "",
             "Peak: (phi, theta) in deg, the largest sample refined between the grid lines "
             "(parabola in dB through its neighbours along theta and along phi); its error is "
             "the angle between the measured and the reference direction. -3 dB width: of "
             "the E-plane cut (phi = 0 / 180 deg) and the H-plane cut (phi = 90 / 270 deg, "
             "interpolated along phi where the grid has no sample), 3 dB below the cut's "
             "maximum, interpolated linearly in dB between samples (`cuts*.png`); n/a where "
             "the beam does not fall 3 dB inside the sampled cap. Errors are measured - "
             "reference.", ""]
    if beams[0].h_plane_reading == CO_READING:
        lines += ["The H-plane is cut from the e_theta readings: for a DUT polarized along "
                  "phi = 0 that is the cross-polar component there (a dual-polarization scan "
                  "cuts it from its e_phi readings, the co-polar ones).", ""]
    return lines + _table(
        ["r (cm)", "peak measured", "peak reference", "peak error (deg)",
         "E-plane width measured (deg)", "E-plane width reference (deg)", "E-plane error (deg)",
         "H-plane width measured (deg)", "H-plane width reference (deg)", "H-plane error (deg)"],
        [[f"{b.radius_m * 100:g}", direction(b.measured), direction(b.reference),
          fmt_deg(b.peak_error_deg), width(b.measured, "e"), width(b.reference, "e"),
          fmt_deg(b.e_beamwidth_error_deg), width(b.measured, "h"), width(b.reference, "h"),
          fmt_deg(b.h_beamwidth_error_deg)] for b in beams])


def render_report_md(scenario_name: str, metrics: ScanMetrics, completeness: Completeness,
                     meta: Mapping[str, Any], plot_names: Sequence[str],
                     repeat: RepeatComparison | None = None,
                     faults: Sequence[PointRecord] = (),
                     object_effect: ObjectEffect | None = None,
                     added: Sequence[PointRecord] = (), base_points: int | None = None,
                     polarization: PolarizationSummary | None = None,
                     reference_source: Mapping[str, Any] | None = None,
                     convergence: RadiusConvergence | None = None,
                     settings: MeasurementSettings | None = None,
                     beams: Sequence[BeamComparison] = ()) -> str:
    """report.md text (pure; :func:`write_report` writes it). ``faults``: the journal's fault
    records (robot or instrument stopped, a reading taken again), in journal order; ``added``:
    the effective records of the points ``[grid.refine]`` added after ``base_points``;
    ``polarization``: a dual-polarization run's co-/cross-polar summary; ``reference_source``:
    the reference's file, type and description; ``convergence``: a multi-radius run's radius
    convergence; ``settings``: the analyzer's settings and the scenario's description;
    ``beams``: per radius, the beam's peak and -3 dB widths against the reference."""
    m, e, t = metrics, metrics.errors, metrics.timing
    name = _escape(scenario_name)
    lines = [f"# Scan report: {name}", ""]
    lines += _settings_section(settings)
    lines += ["## Completeness", "", completeness.summary(), ""]
    measured, cover = m.measured, m.coverage
    if polarization is not None:
        # Counted over every reading, as "expected" is; the metrics' own count is co-polar.
        measured = completeness.expected - len(completeness.missing) - len(
            completeness.invalid) - len(completeness.unreachable)
        cover = measured / completeness.expected if completeness.expected else 0.0
    lines += _table(
        ["expected", "measured (valid)", "coverage", "invalid", "unreachable", "missing",
         "duplicated", "complete"],
        [[str(completeness.expected), str(measured), fmt_num(cover, 3),
          str(len(completeness.invalid)), str(len(completeness.unreachable)),
          str(len(completeness.missing)), str(len(completeness.duplicated)),
          "yes" if completeness.complete else "no"]])
    lines += _faults_section(faults)
    lines += _refinement_section(added, base_points)
    lines += _object_effect_section(object_effect)
    lines += ["", "## Table V: timing and repeatability", ""]
    minutes = t.estimated_lab_s / 60.0
    lines += _table(
        ["points", "dwell (s/pt)", "lab time (s/pt)", "est. lab duration (min)",
         "planning median (ms)", "planning p95 (ms)", "home fallbacks",
         "repeat-scan MAE (dB)", "points compared"],
        [[str(m.points), fmt_num(t.dwell_s_per_point), fmt_num(t.lab_s_per_point),
          fmt_num(minutes), fmt_num(t.planning_median_ms), fmt_num(t.planning_p95_ms),
          str(t.home_fallbacks), fmt_db(repeat.mae_db) if repeat else "n/a",
          str(repeat.points_compared) if repeat else "n/a"]])
    lines += ["", "## Table VI: automated scan vs reference", ""]
    lines += _reference_lines(reference_source)
    lines += _table(
        ["scenario", "MAE (dB)", "RMSE (dB)", "std (dB)", "rho", "SNR (dB)",
         "max P_rx (dBm)", "peak theta (deg)", "peak phi (deg)", "ref. peak theta (deg)",
         "points compared"],
        [[name, fmt_db(e.mae_db), fmt_db(e.rmse_db), fmt_db(e.std_db), fmt_rho(e.pearson),
          fmt_db(m.snr_db), fmt_db(m.max_prx_dbm), fmt_num(m.peak_theta_deg),
          fmt_num(m.peak_phi_deg), fmt_num(m.reference_peak_theta_deg), str(e.n)]])
    if m.noise_floor_dbm is not None:
        lines += ["", f"SNR = max P_rx - noise floor ({fmt_db(m.noise_floor_dbm)} dBm)."]
    if m.reference_missing:
        lines += ["", f"{m.reference_missing} valid points have no reference value and are "
                  "left out of the error statistics."]
    lines += ["", "## Table VII: |error| distribution (dB)", ""]
    lines += _table(["scenario", "min", "median", "std", "max"],
                    [[name, fmt_db(e.min_abs_db), fmt_db(e.median_abs_db),
                      fmt_db(e.std_abs_db), fmt_db(e.max_abs_db)]])
    lines += _beam_section(beams)
    lines += ["", "## Per theta ring", ""]
    lines += _table(
        ["r (cm)", "theta (deg)", "points", "measured", "coverage", "mean P_rx (dBm)",
         "max P_rx (dBm)", "MAE (dB)", "RMSE (dB)", "max abs err (dB)"],
        [[f"{ring.radius_m * 100:g}", f"{ring.theta_deg:g}", str(ring.points),
          str(ring.measured), fmt_num(ring.coverage, 3), fmt_db(ring.mean_prx_dbm),
          fmt_db(ring.max_prx_dbm), fmt_db(ring.errors.mae_db), fmt_db(ring.errors.rmse_db),
          fmt_db(ring.errors.max_abs_db)] for ring in m.rings])
    lines += polarization_section(polarization)
    lines += _convergence_section(convergence)
    lines += ["", "## Plots", ""]
    lines += [f"![{Path(p).stem}]({PLOTS_DIR}/{p})" for p in plot_names]
    meta_rows = _meta_rows(meta)
    if meta_rows:
        lines += ["", "## Run", ""]
        lines += _table(["key", "value"], [[_escape(k), _escape(v)] for k, v in meta_rows])
    return "\n".join(lines) + "\n"


def report_figures(records: Iterable[PointRecord], reference: Reference | None,
                   metrics: ScanMetrics,
                   cut_thetas_deg: Sequence[float] | None = None,
                   object_effect: ObjectEffect | None = None,
                   phi_reference: Mapping[int, float] | None = None) -> dict[str, Figure]:
    """Every plot of the report as a Figure, keyed by file stem (``grid_status``, ``polar_cuts``,
    ``maps``, ``cuts``, ``pattern3d`` per radius, then ``error_histogram``); :func:`write_report`
    saves them as PNG. ``phi_reference``: the reference of a dual-polarization scan's e_phi
    readings (by scan index), which the H-plane cut then shows."""
    specs = _figure_specs(records, reference, metrics, cut_thetas_deg, object_effect,
                          phi_reference)
    return {stem: spec.draw() for stem, spec in specs.items()}


@dataclass(frozen=True)
class _FigureSpec:
    """One plot: its figure function with every argument it reads (the digest is taken of the
    function's name and those arguments, so nothing it reads can be left out of it)."""

    draw: functools.partial
    dpi: int = _DPI

    @property
    def inputs(self) -> tuple:
        return (self.draw.func.__name__, self.draw.args, sorted(self.draw.keywords.items()))


def _figure_specs(records: Iterable[PointRecord], reference: Reference | None,
                  metrics: ScanMetrics, cut_thetas_deg: Sequence[float] | None,
                  object_effect: ObjectEffect | None,
                  phi_reference: Mapping[int, float] | None) -> dict[str, _FigureSpec]:
    records = list(records)
    latest, phi_groups = _co_and_phi_groups(records)
    ref = resolve_reference(latest, reference)
    errors = errors_by_index(latest, reference)
    groups = _radius_groups(latest)
    multi = len(groups) > 1
    specs: dict[str, _FigureSpec] = {}
    for radius, group in groups.items():
        sfx = _suffix(radius, multi)
        mine = {r.index for r in group}
        g_ref = {i: v for i, v in ref.items() if i in mine}
        g_err = {i: v for i, v in errors.items() if i in mine}
        phis = tuple(phi_groups.get(radius, ()))
        phi_ref = (None if phi_reference is None else
                   {r.index: phi_reference[r.index] for r in phis if r.index in phi_reference})
        specs[f"grid_status{sfx}"] = _spec(grid_status_figure, group, radius)
        specs[f"polar_cuts{sfx}"] = _spec(polar_cuts_figure, group, g_ref, radius, cut_thetas_deg)
        specs[f"maps{sfx}"] = _spec(maps_figure, group, g_ref, g_err, radius)
        specs[f"cuts{sfx}"] = _spec(cuts_figure, group, g_ref, radius, phis, phi_ref)
        specs[f"pattern3d{sfx}"] = _spec(pattern3d_figure, group, g_ref, radius)
        if object_effect is not None and object_effect.effect_db:
            specs[f"rf_objects{sfx}"] = _spec(object_effect_figure, group,
                                              object_effect.effect_db, radius,
                                              object_effect.names)
    specs["error_histogram"] = _spec(error_histogram_figure,
                                     [errors[i] for i in sorted(errors)], metrics)
    return specs


def _spec(figure: Callable[..., Figure], *args: Any, dpi: int = _DPI) -> _FigureSpec:
    return _FigureSpec(functools.partial(figure, *args), dpi)


def _canonical(value: Any) -> Any:
    """A JSON-able form of a figure input that changes whenever the value does."""
    if isinstance(value, PointRecord):
        return value.to_json()
    if isinstance(value, Mapping):
        return [[_canonical(k), _canonical(v)] for k, v in sorted(value.items(), key=repr)]
    if isinstance(value, (list, tuple)):
        return [_canonical(v) for v in value]
    if isinstance(value, np.ndarray):
        return [str(value.dtype), list(value.shape), hashlib.sha256(value.tobytes()).hexdigest()]
    if value is None or isinstance(value, (str, bool, int)):
        return value
    return repr(value)  # floats (exact), frozen dataclasses such as the metrics


@functools.lru_cache(maxsize=1)
def _drawing_code_digest() -> str:
    """The drawing code (this module and the modules whose figures or cut helpers it uses) and
    matplotlib's version: a change to either redraws every plot."""
    from raptar_twin.analysis import convergence, cuts

    h = hashlib.sha256(matplotlib.__version__.encode())
    for module in (__file__, cuts.__file__, convergence.__file__):
        h.update(Path(module).read_bytes())
    return h.hexdigest()


def _inputs_digest(spec: _FigureSpec) -> str:
    payload = json.dumps([_drawing_code_digest(), spec.dpi, _canonical(spec.inputs)])
    return hashlib.sha256(payload.encode()).hexdigest()


def _read_manifest(plots: Path) -> dict:
    try:
        manifest = json.loads((plots / FIGURES_MANIFEST).read_text())
    except (OSError, ValueError):
        return {}  # none yet, or unreadable: every plot is drawn
    return manifest if isinstance(manifest, dict) else {}


def _write_figures(plots: Path, specs: Mapping[str, _FigureSpec]) -> list[Path]:
    """Save each plot whose inputs differ from the manifest's (or whose PNG is missing or not
    the one recorded); keep the rest; rewrite the manifest."""
    old = _read_manifest(plots)
    manifest: dict[str, dict[str, str]] = {}
    written = []
    for stem, spec in specs.items():
        path = plots / f"{stem}.png"
        inputs = _inputs_digest(spec)
        entry = old.get(path.name)
        png = _file_digest(path)
        if not (isinstance(entry, dict) and entry.get("inputs") == inputs
                and png is not None and entry.get("png") == png):
            _save(spec.draw(), path, dpi=spec.dpi)
            png = _file_digest(path)
        manifest[path.name] = {"inputs": inputs, "png": png}
        written.append(path)
    write_text_atomic(plots / FIGURES_MANIFEST, json.dumps(manifest, indent=1, sort_keys=True))
    return written


def _file_digest(path: Path) -> str | None:
    try:
        return hashlib.sha256(path.read_bytes()).hexdigest()
    except OSError:
        return None


def write_report(run_dir: str | Path, records: Iterable[PointRecord],
                 reference: Reference | None, metrics: ScanMetrics, scenario_name: str,
                 meta: Mapping[str, Any], *, completeness: Completeness | None = None,
                 repeat: RepeatComparison | None = None,
                 cut_thetas_deg: Sequence[float] | None = None,
                 object_effect: ObjectEffect | None = None,
                 base_points: int | None = None,
                 polarization: PolarizationSummary | None = None,
                 reference_source: Mapping[str, Any] | None = None,
                 convergence: RadiusConvergence | None = None,
                 settings: MeasurementSettings | None = None,
                 phi_reference: Mapping[int, float] | None = None) -> Path:
    """Write ``plots/*.png`` and ``report.md`` into ``run_dir``; returns the report.md path.
    ``base_points``: with ``[grid.refine]``, the base grid's size (higher indices were added);
    ``settings``: the measurement settings report.md shows; ``phi_reference``: the reference
    of a dual-polarization scan's e_phi readings (by scan index; see :func:`report_figures`).

    ``completeness`` defaults to the check against indices 0..metrics.points-1 (index is the
    scan-order position). ``cut_thetas_deg`` picks the polar-cut rings (default: up to
    MAX_CUTS spread over the rings present).
    """
    run_dir = Path(run_dir)
    plots = run_dir / PLOTS_DIR
    plots.mkdir(parents=True, exist_ok=True)
    records = list(records)
    latest = [r for _, r in sorted(latest_by_index(records).items())]
    if completeness is None:
        completeness = check_completeness(records, range(metrics.points))
    specs = _figure_specs(records, reference, metrics, cut_thetas_deg, object_effect,
                          phi_reference)
    if convergence is not None:
        specs[Path(CONVERGENCE_PLOT).stem] = _spec(convergence_figure, convergence,
                                                   dpi=CONVERGENCE_DPI)
    written = _write_figures(plots, specs)
    text = render_report_md(scenario_name, metrics, completeness, meta,
                            [p.name for p in written], repeat,
                            faults=[r for r in records if r.status == "fault"],
                            object_effect=object_effect,
                            added=[r for r in latest if base_points is not None
                                   and r.index >= base_points], base_points=base_points,
                            polarization=polarization, reference_source=reference_source,
                            convergence=convergence, settings=settings,
                            beams=beam_comparisons(records, reference, phi_reference))
    return write_text_atomic(run_dir / REPORT_NAME, text)

