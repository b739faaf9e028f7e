"""Run report: report.md with Table V/VI/VII rows and the PNG plots (paper Figs. 7-8
analogues) beside it.

Built from one :class:`~raptar_twin.analysis.report_inputs.ReportInputs`; the figures are
:mod:`raptar_twin.analysis.report_figures`, the markdown sections
:mod:`raptar_twin.analysis.report_sections`, and :mod:`raptar_twin.analysis.figure_cache`
redraws only the plots whose inputs changed. Figures are saved at 150 dpi and lay themselves
out so that no label or legend falls outside them; every file is written atomically.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

from raptar_twin.analysis import report_sections as md
from raptar_twin.analysis.beam_series import beam_comparisons
from raptar_twin.analysis.convergence import (
    CONVERGENCE_DPI,
    CONVERGENCE_PLOT,
    convergence_figure,
)
from raptar_twin.analysis.figure_cache import write_figures
from raptar_twin.analysis.figure_spec import figure_spec
from raptar_twin.analysis.polarization import polarization_section
from raptar_twin.analysis.report_figures import figure_specs
from raptar_twin.analysis.report_inputs import ReportInputs
from raptar_twin.analysis.tie_point import TIE_PLOT, tie_drift_figure, tie_section
from raptar_twin.files import write_text_atomic
from raptar_twin.run_layout import RunLayout


def render_report_md(report: ReportInputs, plot_names: Sequence[str]) -> str:
    """report.md text (pure; :func:`write_report` writes it), with ``plot_names`` (file names
    in ``plots/``) linked in its Plots section."""
    m = report.metrics
    name = md.md_escape(report.scenario_name)
    beams = beam_comparisons(report.records, report.reference, report.phi_reference)
    lines = [f"# Scan report: {name}", ""]
    lines += md.settings_section(report.settings)
    lines += md.completeness_section(report.completeness, m, report.polarization is not None)
    lines += md.faults_section(report.faults)
    lines += tie_section(report.ties, report.tie_drift_db_max)
    lines += md.refinement_section(report.added, report.base_points)
    lines += md.object_effect_section(report.object_effect)
    lines += md.timing_section(m, report.repeat)
    lines += md.reference_section(name, m, report.reference_source)
    lines += md.error_distribution_section(name, m)
    lines += md.beam_section(beams)
    lines += md.rings_section(m)
    lines += polarization_section(report.polarization)
    lines += md.convergence_section(report.convergence)
    lines += md.plots_section(plot_names)
    lines += md.run_section(report.meta)
    return "\n".join(lines) + "\n"


def write_report(run_dir: str | Path, report: ReportInputs) -> Path:
    """Write ``plots/*.png`` and ``report.md`` into ``run_dir``; returns the report.md path."""
    layout = RunLayout(Path(run_dir))
    layout.plots.mkdir(parents=True, exist_ok=True)
    specs = figure_specs(report.records, report.reference, report.metrics,
                         report.object_effect, report.phi_reference)
    if report.convergence is not None:
        specs[Path(CONVERGENCE_PLOT).stem] = figure_spec(convergence_figure, report.convergence,
                                                         dpi=CONVERGENCE_DPI)
    if report.ties:
        specs[Path(TIE_PLOT).stem] = figure_spec(tie_drift_figure, tuple(report.ties),
                                                 report.tie_drift_db_max)
    written = write_figures(layout.plots, specs)
    return write_text_atomic(layout.report, render_report_md(report, [p.name for p in written]))
