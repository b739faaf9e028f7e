"""A campaign's run directory around the scan loop: the journal opened or resumed, the twin's
reference, and after the scan the exports, the labelled dataset (``run.nc``), metrics and report
(``finish_run``, which ``report`` re-runs on an existing directory)."""

from __future__ import annotations

import json
from dataclasses import dataclass, replace
from pathlib import Path

from raptar_twin.analysis.convergence import RadiusConvergence, radius_convergence
from raptar_twin.analysis.metrics import compute_scan_metrics, resolve_reference
from raptar_twin.analysis.polarization import polarization_summary
from raptar_twin.analysis.reference_csv import write_reference_csv
from raptar_twin.analysis.reference_files import TWIN_REFERENCE
from raptar_twin.analysis.report import (
    PHI_READING,
    MeasurementSettings,
    ObjectEffect,
    beam_comparisons,
    write_report,
)
from raptar_twin.campaign.journal import (
    JOURNAL_NAME,
    SCAN_CSV_NAME,
    Journal,
    export_scan_csv,
    load_meta,
    read_journal,
)
from raptar_twin.campaign.refine import expected_indices, journaled_points
from raptar_twin.cell.scene import nominal_scene
from raptar_twin.errors import ScenarioError
from raptar_twin.files import write_bytes_atomic, write_json_atomic
from raptar_twin.records import CO_POLARIZATION, check_completeness, point_key
from raptar_twin.rf import build_rf_model
from raptar_twin.rf.link_budget import RfModel
from raptar_twin.rf.reference import free_space_reference
from raptar_twin.scenario.grid import nominal_probe_poses, scan_points
from raptar_twin.scenario.objects import rf_plates
from raptar_twin.scenario.spec import Scenario

REFERENCE_NAME = "reference.csv"
METRICS_NAME = "metrics.json"


def reference_powers(scenario: Scenario, points=None,
                     polarization: str = CO_POLARIZATION, dut_pattern=None) -> dict[int, float]:
    """Idealized free-space reference at the nominal poses, keyed by scan index (of the grid,
    or of ``points``, e.g. with a run's added points), with the probe rolled for
    ``polarization``. ``dut_pattern``: a far-field pattern (e.g. a full-wave export) in place
    of the scenario's DUT; the probe's pattern and polarization and the rest of the link stay
    the scenario's."""
    points = scan_points(scenario.grid) if points is None else points
    points = [replace(p, polarization=polarization) for p in points]
    model = build_rf_model(scenario.rf, base_dir=scenario.base_dir)
    if dut_pattern is not None:
        model = RfModel(model.config, dut_pattern, model.probe_pattern, model.reflectors,
                        aperture=model.aperture, secondary_sources=model.secondary_sources)
    dut = nominal_scene(scenario.rig).dut_pose()
    powers = free_space_reference(model, points, dut, nominal_probe_poses(scenario, points))
    return {p.index: float(v) for p, v in zip(points, powers)}


REFERENCE_AT = ("commanded", "executed")


def executed_reference_powers(scenario: Scenario, records, points,
                              polarization: str = CO_POLARIZATION) -> dict[int, float]:
    """The free-space reference at the *executed* probe poses: forward kinematics of each
    point's journaled joints (its last record that has them) in the nominal scene, i.e. the
    lab's kinematics and bracket; a point without joints keeps its commanded pose. This removes
    the robot's placement error from the comparison (position compensation), not the rig's."""
    import numpy as np

    points = [replace(p, polarization=polarization) for p in points]
    joints = {r.index: r.q_rad for r in records
              if r.q_rad is not None and r.polarization == polarization}
    scene = nominal_scene(scenario.rig)
    poses = [scene.fk(np.asarray(joints[p.index], dtype=float))[1].copy()
             if p.index in joints else T
             for p, T in zip(points, nominal_probe_poses(scenario, points))]
    model = build_rf_model(scenario.rf, base_dir=scenario.base_dir)
    powers = free_space_reference(model, points, scene.dut_pose(), poses)
    return {p.index: float(v) for p, v in zip(points, powers)}


@dataclass(frozen=True)
class OpenedJournal:
    journal: Journal
    done: frozenset[tuple[int, str]]  # settled (index, polarization) measurements
    resumed: bool
    note: str | None  # e.g. "dropped a torn last line (57 bytes)"


def open_journal(scenario: Scenario, run_dir: Path, meta: dict, resume: bool) -> OpenedJournal:
    """A new run's journal (scenario copy and meta written first), or a resumed one."""
    if resume:
        state = Journal.resume(run_dir, scenario.hash)
        note = (f"dropped a torn last line ({state.dropped_bytes} bytes)"
                if state.dropped_bytes else None)
        return OpenedJournal(state.journal, state.done_keys, True, note)
    copies = _mesh_copies(scenario, run_dir)  # refused before the run directory is touched
    journal = Journal.create(run_dir, scenario.text, scenario.hash, meta)
    for source, target in copies:
        target.parent.mkdir(parents=True, exist_ok=True)
        write_bytes_atomic(target, source.read_bytes())
    return OpenedJournal(journal, frozenset(), False, None)


def _mesh_copies(scenario: Scenario, run_dir: Path) -> list[tuple[Path, Path]]:
    """(file, copy) for each mesh the scenario names by a relative path: the copy sits at the
    same path beside the run's scenario.toml, so the copy loads (report, resume) on its own."""
    copies = []
    for ref in scenario.meshes:
        if Path(ref.name).is_absolute():
            continue
        if ".." in Path(ref.name).parts:
            raise ScenarioError(scenario.source, "rig", f"mesh {ref.name!r} lies outside the "
                                "scenario's folder; a run directory keeps a copy beside its "
                                "scenario.toml, so give a path inside it (or an absolute one)")
        copies.append((Path(ref.path), run_dir / ref.name))
    return copies


def finish_run(run_dir: Path, scenario: Scenario, *, reference: dict | None = None,
               external: bool = False, write_plots: bool = True,
               reference_source: dict | None = None,
               convergence_threshold_db: float | None = None,
               reference_at: str = "commanded") -> dict:
    """scan.csv, metrics.json and report.md from the journal; returns the metrics.

    ``reference``: keyed by scan index or by (phi_deg, theta_deg, radius_m). By default (and
    whenever ``external`` is False) it is the twin's idealized free-space reference, which is
    also written to reference.csv. ``reference_source``: an external reference's file, type
    and description (``ReferenceFile.to_json_dict``), named in metrics.json, run.nc and the
    report. ``convergence_threshold_db``: the radius-convergence threshold (default: the
    scenario's ``[analysis]``). ``reference_at``: the twin's reference at the commanded (grid)
    poses or at the executed ones (:func:`executed_reference_powers`).
    """
    if reference_at not in REFERENCE_AT:
        raise ScenarioError("<report>", "reference_at",
                            f"must be one of {', '.join(REFERENCE_AT)}, got {reference_at!r}")
    run_dir = Path(run_dir)
    records = read_journal(run_dir / JOURNAL_NAME).records
    points = journaled_points(scenario.grid, records)  # the grid and any points refine added
    executed = reference is None and reference_at == "executed"
    if reference is None:
        reference = (executed_reference_powers(scenario, records, points) if executed
                     else reference_powers(scenario, points))
    if not external:
        write_reference_csv(run_dir / REFERENCE_NAME,
                            [(p.phi_deg, p.theta_deg, p.radius_m) for p in points],
                            [reference[p.index] for p in points])
    export_scan_csv(records, run_dir / SCAN_CSV_NAME)
    polarizations = scenario.grid.polarizations
    completeness = check_completeness(records, expected_indices(scenario.grid, records),
                                      polarizations)
    metrics = compute_scan_metrics(records, reference, expected=len(points))
    result = metrics.to_json_dict() | {"completeness": completeness.to_json_dict()}
    source = dict(TWIN_REFERENCE) if not external else dict(reference_source or {
        "file": "(not named)", "type": "external", "description": "external reference"})
    if executed:
        source["description"] = ("the twin's free-space reference at the executed probe poses "
                                 "(forward kinematics of the journaled joints)")
    if not external:
        source["reference_at"] = "executed" if executed else "commanded"
    convergence = radius_convergence(records, scenario.analysis.convergence_threshold_db
                                     if convergence_threshold_db is None
                                     else convergence_threshold_db)
    result |= {"reference": source,
               "radius_convergence": convergence.to_json_dict() if convergence else None}
    # Per polarization: the co-polar reference is the run's; the others are the twin's, with
    # the probe rolled (an external reference file is co-polar only).
    references = {CO_POLARIZATION: reference} | {
        p: {} if external else executed_reference_powers(scenario, records, points, p)
        if executed else reference_powers(scenario, points, p)
        for p in polarizations if p != CO_POLARIZATION}
    summary = None
    if len(polarizations) > 1:
        by_index = {p: resolve_reference(records, ref) if p == CO_POLARIZATION else ref
                    for p, ref in references.items()}  # an external one may be by coordinates
        summary = polarization_summary(records, by_index, len(points),
                                       -scenario.rf.cross_pol_floor_db)
        result["polarization"] = summary.to_json_dict()
    # Peak direction and -3 dB widths per radius, measured and reference (cheap: numpy cuts).
    result["beam"] = [b.to_json_dict() for b in beam_comparisons(
        records, reference, references.get(PHI_READING))]
    write_run_dataset(run_dir, scenario, records, points, references, external,
                      reference_source=source, convergence=convergence)
    write_json_atomic(run_dir / METRICS_NAME, result)
    if write_plots:
        write_report(run_dir, records, reference, metrics, scenario.name, load_meta(run_dir),
                     completeness=completeness, object_effect=object_rf_effect(scenario),
                     base_points=scenario.grid.point_count if scenario.grid.refine else None,
                     polarization=summary, reference_source=source,
                     convergence=convergence, settings=MeasurementSettings.of(scenario),
                     phi_reference=references.get(PHI_READING))
    return result


def object_rf_effect(scenario: Scenario) -> ObjectEffect | None:
    """The noise-free twin with minus without the objects' RF roles at the nominal probe poses
    (None when no object has one): what the report shows of a fascia or a drone arm."""
    plates = rf_plates(scenario.rig, scenario.rf)
    if not plates:
        return None
    points = scan_points(scenario.grid)
    dut = nominal_scene(scenario.rig).dut_pose()
    poses = nominal_probe_poses(scenario, points)
    with_roles = build_rf_model(scenario.rf, base_dir=scenario.base_dir, plates=plates)
    without = build_rf_model(scenario.rf, base_dir=scenario.base_dir)
    effect = {p.index: with_roles.link_budget(T, dut).total_power_dbm
              - without.link_budget(T, dut).total_power_dbm for p, T in zip(points, poses)}
    return ObjectEffect(tuple(pl.name for pl in plates), effect)


def write_run_dataset(run_dir: Path, scenario: Scenario, records, points,
                      references: dict[str, dict], external: bool, *,
                      reference_source: dict | None = None,
                      convergence: RadiusConvergence | None = None) -> Path:
    """run.nc: the effective record per grid point and polarization as a labelled array (see
    analysis.dataset). ``references``: per polarization, keyed by index or coordinates. The
    reference's file and type and the radius convergence are dataset attributes."""
    from raptar_twin.analysis.dataset import DATASET_NAME, build_dataset, write_dataset

    polarizations = scenario.grid.polarizations
    by_key: dict[tuple[int, str], float | None] = {}
    planned: dict[tuple[int, str], list[float]] = {}
    for pol in polarizations:
        ref = references.get(pol, {})
        rolled = [replace(p, polarization=pol) for p in points]
        for p, T in zip(rolled, nominal_probe_poses(scenario, rolled)):
            by_key[p.scan_key] = ref.get(p.index,
                                         ref.get(point_key(p.phi_deg, p.theta_deg, p.radius_m)))
            planned[p.scan_key] = T[:3, 3].tolist()
    meta = load_meta(run_dir)
    attrs = {"title": f"raptar_twin run of {scenario.name}", "scenario": scenario.name,
             "scenario_description": scenario.description, "scenario_hash": scenario.hash,
             "reference": "external" if external else "twin free-space reference (nominal poses)",
             **_reference_attrs(reference_source), **_convergence_attrs(convergence),
             # how the run was made: the start's software and backends, then every session's
             **{k: meta.get(k) for k in ("seed", "day", "backends", "versions", "project",
                                         "invocation", "started_utc", "ended_utc", "exit",
                                         "sessions", "journal_schema_version")},
             "frequency_hz": scenario.rf.freq_hz, "dwell_s": scenario.acquisition.dwell_s,
             "span_hz": scenario.acquisition.span_hz, "rbw_hz": scenario.acquisition.rbw_hz}
    if len(polarizations) > 1:
        attrs |= {"co_polarization": CO_POLARIZATION,
                  "declared_cross_polar_discrimination_db": -scenario.rf.cross_pol_floor_db}
    dataset = build_dataset(records, planned,
                            {k: v for k, v in by_key.items() if v is not None}, attrs,
                            [(p.index, p.phi_deg, p.theta_deg, p.radius_m) for p in points],
                            polarizations)
    return write_dataset(dataset, run_dir / DATASET_NAME)


def _reference_attrs(source: dict | None) -> dict:
    if source is None:
        return {}
    return {"reference": source["description"], "reference_file": source["file"],
            "reference_type": source["type"]}


def _convergence_attrs(convergence: RadiusConvergence | None) -> dict:
    """Flat attributes (NetCDF has no nesting): the radius (NaN: not converged) and the steps
    as JSON text."""
    if convergence is None:
        return {}
    radius = convergence.convergence_radius_m
    return {"convergence_threshold_db": convergence.threshold_db,
            "convergence_radius_m": float("nan") if radius is None else radius,
            "radius_convergence": convergence.to_json_dict()["steps"]}


def load_metrics(run_dir: Path) -> dict:
    """metrics.json of a run directory (ScenarioError if missing or malformed)."""
    path = Path(run_dir) / METRICS_NAME
    try:
        metrics = json.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise ScenarioError(str(path), "-", "missing; run the report of this run first") from None
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise ScenarioError(str(path), "-", f"invalid JSON: {exc}") from None
    if not isinstance(metrics, dict):
        raise ScenarioError(str(path), "-", "expected a JSON object")
    return metrics
