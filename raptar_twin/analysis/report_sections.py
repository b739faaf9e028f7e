"""The sections of report.md, each a list of markdown lines: measurement settings,
completeness, faults, refinement, the objects' RF roles, Tables V-VII, the beam, the theta
rings, radius convergence, the plots and the run's meta. Pure text; report.py joins them."""

from __future__ import annotations

from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from raptar_twin.analysis.convergence import CONVERGENCE_PLOT, RadiusConvergence
from raptar_twin.analysis.cuts import BeamComparison
from raptar_twin.analysis.metrics import ErrorStats, RepeatComparison, ScanMetrics
from raptar_twin.analysis.number_format import fmt_db, fmt_deg, fmt_hz, fmt_num, fmt_rho
from raptar_twin.analysis.report_inputs import MeasurementSettings, ObjectEffect
from raptar_twin.records import Completeness, PointRecord
from raptar_twin.run_layout import RunLayout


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


def md_escape(text: str) -> str:
    return text.replace("|", "\\|").replace("\n", " ")


def faults_section(faults: Sequence[PointRecord]) -> list[str]:
    if not faults:
        return ["", "## Faults", "", "None: no point needed a recovery or a second attempt."]
    retried = {r.index for r in faults}
    lines = ["", "## Faults", "",
             f"{len(faults)} faults at {len(retried)} points; every point after a fault was "
             "tried again (after recovery, or in a resumed run).", ""]
    return lines + _table(["point", "phi (deg)", "theta (deg)", "lab time (s)", "what happened"],
                          [[str(r.index), f"{r.phi_deg:g}", f"{r.theta_deg:g}",
                            fmt_num(r.lab_time_s), md_escape(r.reason or "")] for r in faults])


def refinement_section(added: Sequence[PointRecord], base_points: int | None) -> list[str]:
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
    return [f"Reference: `{md_escape(str(source['file']))}`, "
            f"{md_escape(str(source['description']))} (type `{source['type']}`).", ""]


def convergence_section(convergence: RadiusConvergence | None) -> list[str]:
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


def object_effect_section(effect: ObjectEffect | None) -> list[str]:
    if effect is None or not effect.effect_db:
        return []
    values = sorted(effect.effect_db.values())
    return ["", "## RF roles of the scenario's objects", "",
            f"The twin with minus without the RF roles of {md_escape(', '.join(effect.names))} "
            "(noise-free, nominal probe poses; `rf_objects*.png`): min "
            f"{fmt_db(values[0])}, median {fmt_db(float(np.median(values)))}, max "
            f"{fmt_db(values[-1])}, mean |difference| "
            f"{fmt_db(float(np.mean(np.abs(values))))}."]


def settings_section(settings: MeasurementSettings | None) -> list[str]:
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
        lines += [md_escape(s.description), ""]
    return lines + _table(["setting", "value"], rows) + [""]


def beam_section(beams: Sequence[BeamComparison]) -> list[str]:
    if not beams:
        return []

    def peak(summary: Any) -> str:
        if summary is None or summary.peak_theta_deg is None:
            return "n/a"
        return f"({fmt_deg(summary.peak_phi_deg)}, {fmt_deg(summary.peak_theta_deg)})"

    def direction(summary: Any) -> str:
        if summary is None or summary.refined_peak_theta_deg is None:
            return "n/a"
        return (f"({fmt_deg(summary.refined_peak_phi_deg)}, "
                f"{fmt_deg(summary.refined_peak_theta_deg)})")

    def width(summary: Any, plane: str) -> str:
        return "n/a" if summary is None else fmt_deg(getattr(summary, f"{plane}_beamwidth_deg"))

    h_plane = any(b.h_plane_reading is not None for b in beams)
    lines = ["", "## Beam: peak, beam direction and -3 dB widths", "",
             "Peak: (phi, theta) in deg of the strongest sample, as in Table VI. Beam "
             "direction: the peak refined between the grid lines (parabola in dB through its "
             "neighbours along theta and along phi); its error is the angle between the "
             "measured and the reference direction. -3 dB width: of the E-plane cut (phi = 0 / "
             "180 deg)" + (" and the H-plane cut (phi = 90 / 270 deg, interpolated along phi "
                           "where the grid has no sample)" if h_plane else "")
             + ", 3 dB below the cut's maximum, interpolated linearly in dB between samples "
             "(`cuts*.png`); n/a where the beam does not fall 3 dB inside the sampled cap. "
             "Errors are measured - reference.", ""]
    if h_plane:
        lines += ["The H-plane is cut from the e_phi readings, the co-polar ones there for a "
                  "DUT polarized along phi = 0.", ""]
    else:
        lines += ["No H-plane width: a single-polarization scan reads e_theta, which at phi = "
                  "90 / 270 deg is the cross-polar component of a DUT polarized along phi = 0 "
                  "(a dual-polarization scan gives it from its e_phi readings).", ""]
    header = ["r (cm)", "peak measured", "peak reference", "beam direction measured",
              "beam direction reference", "direction error (deg)",
              "E-plane width measured (deg)", "E-plane width reference (deg)",
              "E-plane error (deg)"]
    if h_plane:
        header += ["H-plane width measured (deg)", "H-plane width reference (deg)",
                   "H-plane error (deg)"]
    rows = []
    for b in beams:
        row = [f"{b.radius_m * 100:g}", peak(b.measured), peak(b.reference),
               direction(b.measured), direction(b.reference), fmt_deg(b.peak_error_deg),
               width(b.measured, "e"), width(b.reference, "e"), fmt_deg(b.e_beamwidth_error_deg)]
        if h_plane:
            row += [width(b.measured, "h"), width(b.reference, "h"),
                    fmt_deg(b.h_beamwidth_error_deg)]
        rows.append(row)
    return lines + _table(header, rows)


def completeness_section(completeness: Completeness, metrics: ScanMetrics,
                         dual_polarization: bool) -> list[str]:
    measured, cover = metrics.measured, metrics.coverage
    if dual_polarization:
        # Counted over every reading, as "expected" is; the metrics' own count is co-polar.
        measured = completeness.expected - len(completeness.missing) - len(
            completeness.invalid) - len(completeness.unreachable)
        cover = measured / completeness.expected if completeness.expected else 0.0
    return ["## Completeness", "", completeness.summary(), ""] + _table(
        ["expected", "measured (valid)", "coverage", "invalid", "unreachable", "missing",
         "duplicated", "complete"],
        [[str(completeness.expected), str(measured), fmt_num(cover, 3),
          str(len(completeness.invalid)), str(len(completeness.unreachable)),
          str(len(completeness.missing)), str(len(completeness.duplicated)),
          "yes" if completeness.complete else "no"]])


def timing_section(metrics: ScanMetrics, repeat: RepeatComparison | None) -> list[str]:
    """Table V: timing and repeatability."""
    m, t = metrics, metrics.timing
    minutes = t.estimated_lab_s / 60.0
    return ["", "## Table V: timing and repeatability", ""] + _table(
        ["points", "dwell (s/pt)", "lab time (s/pt)", "est. lab duration (min)",
         "planning median (ms)", "planning p95 (ms)", "home fallbacks",
         "repeat-scan MAE (dB)", "points compared"],
        [[str(m.points), fmt_num(t.dwell_s_per_point), fmt_num(t.lab_s_per_point),
          fmt_num(minutes), fmt_num(t.planning_median_ms), fmt_num(t.planning_p95_ms),
          str(t.home_fallbacks), fmt_db(repeat.mae_db) if repeat else "n/a",
          str(repeat.points_compared) if repeat else "n/a"]])


def _mask_label(name: str, metrics: ScanMetrics) -> str:
    return f"{name}, within {metrics.dynamic_range_db:g} dB of the peak"


def _mask_note(metrics: ScanMetrics) -> list[str]:
    if metrics.masked_errors is None:
        return []
    return ["", f"Second row: the same statistics over the {metrics.masked_errors.n} points "
            f"whose reference lies within {metrics.dynamic_range_db:g} dB of its sphere's "
            "reference peak (`[analysis] dynamic_range_db`), leaving out the nulls where the "
            "analyzer reads its noise floor (`error_histogram.png`, `cuts*.png`); the first "
            "row is over every point, as the paper's Table VI."]


def reference_section(name: str, metrics: ScanMetrics,
                      reference_source: Mapping[str, Any] | None) -> list[str]:
    """Table VI: the automated scan against the reference (``name``: escaped already)."""
    m = metrics

    def row(label: str, e: ErrorStats) -> list[str]:
        return [label, fmt_db(e.mae_db), fmt_db(e.rmse_db), fmt_db(e.std_db), fmt_rho(e.pearson),
                fmt_db(m.snr_db), fmt_db(m.max_prx_dbm), fmt_num(m.peak_theta_deg),
                fmt_num(m.peak_phi_deg), fmt_num(m.reference_peak_theta_deg), str(e.n)]

    rows = [row(name, m.errors)]
    if m.masked_errors is not None:
        rows.append(row(_mask_label(name, m), m.masked_errors))
    lines = ["", "## Table VI: automated scan vs reference", ""]
    lines += _reference_lines(reference_source)
    lines += _table(
        ["scenario", "MAE (dB)", "RMSE (dB)", "std (dB)", "rho", "SNR (dB)",
         "max P_rx (dBm)", "peak theta (deg)", "peak phi (deg)", "ref. peak theta (deg)",
         "points compared"], rows)
    lines += _mask_note(m)
    if m.noise_floor_dbm is not None:
        lines += ["", f"SNR = max P_rx - noise floor ({fmt_db(m.noise_floor_dbm)} dBm). Peak: "
                  "the strongest sample."]
    if m.reference_missing:
        lines += ["", f"{m.reference_missing} valid points have no reference value and are "
                  "left out of the error statistics."]
    return lines


def error_distribution_section(name: str, metrics: ScanMetrics) -> list[str]:
    """Table VII: the |error| distribution (``name``: escaped already), over every point and
    over the points above the dynamic-range mask."""
    def row(label: str, e: ErrorStats) -> list[str]:
        return [label, fmt_db(e.min_abs_db), fmt_db(e.median_abs_db), fmt_db(e.std_abs_db),
                fmt_db(e.max_abs_db)]

    rows = [row(name, metrics.errors)]
    if metrics.masked_errors is not None:
        rows.append(row(_mask_label(name, metrics), metrics.masked_errors))
    return ["", "## Table VII: |error| distribution (dB)", ""] + _table(
        ["scenario", "min", "median", "std", "max"], rows)


def rings_section(metrics: ScanMetrics) -> list[str]:
    return ["", "## Per theta ring", ""] + _table(
        ["r (cm)", "theta (deg)", "points", "measured", "coverage", "mean P_rx (dBm)",
         "max P_rx (dBm)", "MAE (dB)", "RMSE (dB)", "max abs err (dB)"],
        [[f"{ring.radius_m * 100:g}", f"{ring.theta_deg:g}", str(ring.points),
          str(ring.measured), fmt_num(ring.coverage, 3), fmt_db(ring.mean_prx_dbm),
          fmt_db(ring.max_prx_dbm), fmt_db(ring.errors.mae_db), fmt_db(ring.errors.rmse_db),
          fmt_db(ring.errors.max_abs_db)] for ring in metrics.rings])


def plots_section(plot_names: Sequence[str]) -> list[str]:
    return ["", "## Plots", ""] + [f"![{Path(p).stem}]({RunLayout.PLOTS}/{p})"
                                   for p in plot_names]


def run_section(meta: Mapping[str, Any]) -> list[str]:
    meta_rows = _meta_rows(meta)
    if not meta_rows:
        return []
    return ["", "## Run", ""] + _table(["key", "value"], [[md_escape(k), md_escape(v)]
                                                          for k, v in meta_rows])
