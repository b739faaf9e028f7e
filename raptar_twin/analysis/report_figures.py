"""Which figures a report has: per radius the executed grid, the principal-plane cuts on polar
and on cartesian axes, the maps and the 3-D view (and the objects' RF effect where there is
one, and a dual-polarization scan's co- and cross-polar maps), then the error histogram over
every radius. Plot files (per radius ``r``; the ``_r<mm>mm`` suffix appears only when the run
holds more than one radius):

- ``plots/grid_status[_rXXmm].png``  executed grid, phi/theta polar scatter coloured by status
- ``plots/polar_cuts[_rXXmm].png``   E- and H-plane cuts on polar axes, dB below the peak
- ``plots/maps[_rXXmm].png``         theta-phi maps of measured and reference (one colour
  scale) and error
- ``plots/polarization_maps[_rXXmm].png``  dual polarization: co-polar and cross-polar
  readings (one colour scale) and the cross-polar ratio
- ``plots/cuts[_rXXmm].png``         E- and H-plane cuts in dB below the peak, -3 dB widths,
  the noise floor and the dynamic-range mask
- ``plots/pattern3d[_rXXmm].png``    3-D view of the sampled pattern (dB below the peak)
- ``plots/error_histogram.png``      histogram of error_db = measured - reference (all radii),
  and of the points above the dynamic-range mask
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping

from matplotlib.figure import Figure

from raptar_twin.analysis.beam_series import co_and_phi_groups, radius_groups
from raptar_twin.analysis.figure_spec import FigureSpec, figure_spec
from raptar_twin.analysis.map_figures import (
    grid_status_figure,
    maps_figure,
    object_effect_figure,
    polarization_maps_figure,
)
from raptar_twin.analysis.metrics import (
    Reference,
    ScanMetrics,
    above_mask,
    errors_by_index,
    resolve_reference,
)
from raptar_twin.analysis.pattern_figures import (
    FloorLines,
    cuts_figure,
    error_histogram_figure,
    pattern3d_figure,
    polar_cuts_figure,
)
from raptar_twin.analysis.report_inputs import ObjectEffect
from raptar_twin.records import PointRecord


def _suffix(radius_m: float, multi: bool) -> str:
    return f"_r{radius_m * 1000:g}mm" if multi else ""


def report_figures(records: Iterable[PointRecord], reference: Reference | None,
                   metrics: ScanMetrics, object_effect: ObjectEffect | None = None,
                   phi_reference: Mapping[int, float] | None = None) -> dict[str, Figure]:
    """Every plot of the report as a Figure, keyed by file stem (``grid_status``,
    ``polar_cuts``, ``maps``, [``polarization_maps``], ``cuts``, ``pattern3d`` per radius, then
    ``error_histogram``); the report saves them as PNG. ``phi_reference``: the reference of a
    dual-polarization scan's e_phi readings (by scan index), which the H-plane cut then shows."""
    specs = figure_specs(records, reference, metrics, object_effect, phi_reference)
    return {stem: spec.draw() for stem, spec in specs.items()}


def figure_specs(records: Iterable[PointRecord], reference: Reference | None,
                 metrics: ScanMetrics, object_effect: ObjectEffect | None,
                 phi_reference: Mapping[int, float] | None) -> dict[str, FigureSpec]:
    """The report's plots (see the module doc) as figure specs, keyed by file stem."""
    records = list(records)
    latest, phi_groups = co_and_phi_groups(records)
    ref = resolve_reference(latest, reference)
    errors = errors_by_index(latest, reference)
    floors = FloorLines(metrics.noise_floor_dbm, metrics.dynamic_range_db if ref else None)
    groups = radius_groups(latest)
    multi = len(groups) > 1
    specs: dict[str, FigureSpec] = {}
    for radius, group in groups.items():
        sfx = _suffix(radius, multi)
        mine = {r.index for r in group}
        g_ref = {i: v for i, v in ref.items() if i in mine}
        g_err = {i: v for i, v in errors.items() if i in mine}
        phis = tuple(phi_groups.get(radius, ()))
        phi_ref = (None if phi_reference is None else
                   {r.index: phi_reference[r.index] for r in phis if r.index in phi_reference})
        specs[f"grid_status{sfx}"] = figure_spec(grid_status_figure, group, radius)
        specs[f"polar_cuts{sfx}"] = figure_spec(polar_cuts_figure, group, g_ref, radius, phis,
                                                phi_ref, floors)
        specs[f"maps{sfx}"] = figure_spec(maps_figure, group, g_ref, g_err, radius)
        if phis:
            specs[f"polarization_maps{sfx}"] = figure_spec(polarization_maps_figure, group,
                                                           phis, radius)
        specs[f"cuts{sfx}"] = figure_spec(cuts_figure, group, g_ref, radius, phis, phi_ref,
                                          floors)
        specs[f"pattern3d{sfx}"] = figure_spec(pattern3d_figure, group, g_ref, radius, phis,
                                               phi_ref)
        if object_effect is not None and object_effect.effect_db:
            specs[f"rf_objects{sfx}"] = figure_spec(object_effect_figure, group,
                                                    object_effect.effect_db, radius,
                                                    object_effect.names)
    masked = (None if metrics.dynamic_range_db is None else
              above_mask(latest, ref, metrics.dynamic_range_db))
    specs["error_histogram"] = figure_spec(
        error_histogram_figure, [errors[i] for i in sorted(errors)], metrics,
        None if masked is None else [errors[i] for i in sorted(errors) if i in masked])
    return specs
