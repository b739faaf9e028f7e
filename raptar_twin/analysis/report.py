"""Run report: PNG plots (paper Figs. 7-8 analogues) and report.md with Table V/VI/VII rows.

Pure and headless: builds matplotlib ``Figure`` objects on the Agg canvas directly (no pyplot,
no global backend switch), so it runs in CI and never opens a window. Every file is written
atomically. Plot files (per radius ``r``; the ``_r<mm>mm`` suffix appears only when the run
holds more than one radius):

- ``plots/grid_status[_rXXmm].png``  executed grid, phi/theta polar scatter coloured by status
- ``plots/polar_cuts[_rXXmm].png``   measured vs reference P_rx over phi at chosen theta rings
- ``plots/maps[_rXXmm].png``         theta-phi maps of measured, reference and error
- ``plots/error_histogram.png``      histogram of error_db = measured - reference (all radii)
"""

from __future__ import annotations

import io
import math
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from raptar_twin.analysis.metrics import (
    Reference,
    RepeatComparison,
    ScanMetrics,
    errors_by_index,
    resolve_reference,
)
from raptar_twin.files import write_bytes_atomic, write_text_atomic
from raptar_twin.records import (
    Completeness,
    PointRecord,
    check_completeness,
    latest_by_index,
)

REPORT_NAME = "report.md"
PLOTS_DIR = "plots"
#: Status colours (colour-blind-safe-ish: green / orange / red / purple).
STATUS_COLOURS: dict[str, str] = {"measured": "#2ca02c", "invalid": "#ff7f0e",
                                  "unreachable": "#d62728", "fault": "#9467bd"}
MAX_CUTS = 4
_DPI = 100


# --------------------------------------------------------------------------------------------
# Number formatting (report.md; tests use the same helpers)


def fmt_db(value: float | None) -> str:
    """dB / dBm values: two decimals, 'n/a' when undefined."""
    return "n/a" if value is None or not math.isfinite(value) else f"{value:.2f}"


def fmt_rho(value: float | None) -> str:
    """Correlation: three decimals (paper style 0.988)."""
    return "n/a" if value is None or not math.isfinite(value) else f"{value:.3f}"


def fmt_num(value: float | None, digits: int = 1) -> str:
    return "n/a" if value is None or not math.isfinite(value) else f"{value:.{digits}f}"


# --------------------------------------------------------------------------------------------
# Plot helpers


def _new_figure(width_in: float, height_in: float) -> Figure:
    fig = Figure(figsize=(width_in, height_in), dpi=_DPI)
    FigureCanvasAgg(fig)
    return fig


def _save(fig: Figure, path: Path) -> Path:
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=_DPI)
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
    fig = _new_figure(5.5, 5.0)
    ax = fig.add_subplot(projection="polar")
    for status, colour in STATUS_COLOURS.items():
        pts = [r for r in records if r.status == status]
        if pts:
            ax.scatter(np.radians([r.phi_deg for r in pts]), [r.theta_deg for r in pts],
                       c=colour, s=22, label=f"{status} ({len(pts)})", edgecolors="none")
    theta_max = max((r.theta_deg for r in records), default=90.0)
    ax.set_ylim(0.0, max(theta_max * 1.08, 1.0))
    ax.set_title(f"Executed grid, r = {radius_m * 100:g} cm (radial: theta, deg)")
    ax.legend(loc="upper left", bbox_to_anchor=(1.02, 1.0), fontsize=8)
    fig.tight_layout()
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
        ax.set_xlabel("phi (deg)")
        ax.set_ylabel("theta (deg)")
        ax.set_title(title, fontsize=10)
    fig.suptitle(f"theta-phi maps, r = {radius_m * 100:g} cm")
    fig.tight_layout()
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


def render_report_md(scenario_name: str, metrics: ScanMetrics, completeness: Completeness,
                     meta: Mapping[str, Any], plot_names: Sequence[str],
                     repeat: RepeatComparison | None = None,
                     faults: Sequence[PointRecord] = (),
                     object_effect: ObjectEffect | None = None,
                     added: Sequence[PointRecord] = (), base_points: int | None = None) -> str:
    """report.md text (pure; :func:`write_report` writes it). ``faults``: the journal's fault
    records (robot or instrument stopped, a reading taken again), in journal order; ``added``:
    the effective records of the points ``[grid.refine]`` added after ``base_points``."""
    m, e, t = metrics, metrics.errors, metrics.timing
    name = _escape(scenario_name)
    lines = [f"# Scan report: {name}", ""]
    lines += ["## Completeness", "", completeness.summary(), ""]
    lines += _table(
        ["expected", "measured (valid)", "coverage", "invalid", "unreachable", "missing",
         "duplicated", "complete"],
        [[str(completeness.expected), str(m.measured), fmt_num(m.coverage, 3),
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
    lines += ["", "## Per theta ring", ""]
    lines += _table(
        ["r (cm)", "theta (deg)", "points", "measured", "coverage", "mean P_rx (dBm)",
         "max P_rx (dBm)", "MAE (dB)", "RMSE (dB)", "max abs err (dB)"],
        [[f"{ring.radius_m * 100:g}", f"{ring.theta_deg:g}", str(ring.points),
          str(ring.measured), fmt_num(ring.coverage, 3), fmt_db(ring.mean_prx_dbm),
          fmt_db(ring.max_prx_dbm), fmt_db(ring.errors.mae_db), fmt_db(ring.errors.rmse_db),
          fmt_db(ring.errors.max_abs_db)] for ring in m.rings])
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
                   object_effect: ObjectEffect | None = None) -> dict[str, Figure]:
    """Every plot of the report as a Figure, keyed by file stem (``grid_status``, ``polar_cuts``,
    ``maps`` per radius, then ``error_histogram``); :func:`write_report` saves them as PNG."""
    latest = [r for _, r in sorted(latest_by_index(records).items())]
    ref = resolve_reference(latest, reference)
    errors = errors_by_index(latest, reference)
    groups = _radius_groups(latest)
    multi = len(groups) > 1
    figures: dict[str, Figure] = {}
    for radius, group in groups.items():
        sfx = _suffix(radius, multi)
        figures[f"grid_status{sfx}"] = grid_status_figure(group, radius)
        figures[f"polar_cuts{sfx}"] = polar_cuts_figure(group, ref, radius, cut_thetas_deg)
        figures[f"maps{sfx}"] = maps_figure(group, ref, errors, radius)
        if object_effect is not None and object_effect.effect_db:
            figures[f"rf_objects{sfx}"] = object_effect_figure(group, object_effect.effect_db,
                                                               radius, object_effect.names)
    figures["error_histogram"] = error_histogram_figure([errors[i] for i in sorted(errors)],
                                                        metrics)
    return figures


def write_report(run_dir: str | Path, records: Iterable[PointRecord],
                 reference: Reference | None, metrics: ScanMetrics, scenario_name: str,
                 meta: Mapping[str, Any], *, completeness: Completeness | None = None,
                 repeat: RepeatComparison | None = None,
                 cut_thetas_deg: Sequence[float] | None = None,
                 object_effect: ObjectEffect | None = None,
                 base_points: int | None = None) -> Path:
    """Write ``plots/*.png`` and ``report.md`` into ``run_dir``; returns the report.md path.
    ``base_points``: with ``[grid.refine]``, the base grid's size (higher indices were added).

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
    figures = report_figures(latest, reference, metrics, cut_thetas_deg, object_effect)
    written = [_save(fig, plots / f"{stem}.png") for stem, fig in figures.items()]
    text = render_report_md(scenario_name, metrics, completeness, meta,
                            [p.name for p in written], repeat,
                            faults=[r for r in records if r.status == "fault"],
                            object_effect=object_effect,
                            added=[r for r in latest if base_points is not None
                                   and r.index >= base_points], base_points=base_points)
    return write_text_atomic(run_dir / REPORT_NAME, text)

