"""A campaign's run directory around the scan loop: the journal opened or resumed, the twin's
reference, and after the scan the exports, the labelled dataset (``run.nc``), metrics and report
(``finish_run``, which ``report`` re-runs on an existing directory).

The twin's reference needs the DUT's pose in the nominal cell and, at the executed poses, the
probe's pose at each journaled joint configuration: both are recorded in ``frames.json`` when
the run is made (:mod:`raptar_twin.analysis.run_frames`), so a report of a finished run reads
them and compiles no MuJoCo cell; a run without the record gets it rebuilt."""

from __future__ import annotations

import json
from dataclasses import dataclass, replace
from pathlib import Path

from raptar_twin.analysis.beam_series import PHI_READING, beam_comparisons
from raptar_twin.analysis.convergence import RadiusConvergence, radius_convergence
from raptar_twin.analysis.metrics import compute_scan_metrics, resolve_reference
from raptar_twin.analysis.polarization import polarization_summary
from raptar_twin.analysis.reference_csv import write_reference_csv
from raptar_twin.analysis.reference_files import TWIN_REFERENCE
from raptar_twin.analysis.report import write_report
from raptar_twin.analysis.report_inputs import MeasurementSettings, ObjectEffect, ReportInputs
from raptar_twin.analysis.run_frames import RunFrames, joints_key, read_run_frames, write_run_frames
from raptar_twin.campaign.journal import (
    Journal,
    load_meta,
    read_journal,
)
from raptar_twin.campaign.refine import expected_indices, journaled_points
from raptar_twin.campaign.scan_csv import export_scan_csv
from raptar_twin.errors import ScenarioError
from raptar_twin.files import (
    remove_stale_temps,
    write_bytes_atomic,
    write_json_atomic,
)
from raptar_twin.input_files import read_input_bytes
from raptar_twin.records import CO_POLARIZATION, check_completeness, point_key
from raptar_twin.rf import build_rf_model
from raptar_twin.rf.link_budget import RfModel
from raptar_twin.rf.patterns import TablePattern
from raptar_twin.rf.reference import dut_directions, free_space_reference
from raptar_twin.run_layout import RunLayout
from raptar_twin.scenario.grid import nominal_probe_poses, scan_points
from raptar_twin.scenario.meshes import read_mesh_bytes
from raptar_twin.scenario.objects import rf_plates
from raptar_twin.scenario.spec import Scenario

#: Kept for the campaign modules (run, status) that still name metrics.json by this constant.
METRICS_NAME = RunLayout.METRICS
#: metrics.json is a few kB (per radius a beam table); a larger one is no metrics file of ours.
MAX_METRICS_BYTES = 64 << 20


def build_run_frames(scenario: Scenario, records) -> RunFrames:
    """The frames of :mod:`~raptar_twin.analysis.run_frames` from the nominal MuJoCo cell."""
    from raptar_twin.cell.joint_poses import poses_at_joints
    from raptar_twin.cell.scene import nominal_scene

    scene = nominal_scene(scenario.rig)
    poses = {joints_key(r.q_rad): poses_at_joints(scene, r.q_rad)[1]
             for r in records if r.q_rad is not None}
    return RunFrames(scenario.hash, scene.dut_pose(), poses)


def run_frames(run_dir: Path, scenario: Scenario, records) -> RunFrames:
    """The run's recorded frames when they cover ``records``; else rebuilt and recorded."""
    layout = RunLayout(Path(run_dir))
    frames = read_run_frames(layout)
    if frames is None or not frames.covers(scenario.hash, records):
        frames = build_run_frames(scenario, records)
        write_run_frames(layout, frames)
    return frames


def _nominal_dut_pose(scenario: Scenario):
    from raptar_twin.cell.scene import nominal_scene

    return nominal_scene(scenario.rig).dut_pose()


def reference_powers(scenario: Scenario, points=None, polarization: str = CO_POLARIZATION,
                     dut_pattern=None, dut_pose=None) -> dict[int, float]:
    """Idealized free-space reference at the nominal poses, keyed by scan index (of the grid,
    or of ``points``, e.g. with a run's added points), with the probe rolled for
    ``polarization``. ``dut_pattern``: a far-field pattern (e.g. a full-wave export) in place
    of the scenario's DUT; the probe's pattern and polarization and the rest of the link stay
    the scenario's, and only points whose direction the pattern samples get a reference
    (``TablePattern.sampled``: outside its region a table makes values up). ``dut_pose``:
    T_world_dut (default: the nominal cell's, built for it)."""
    points = scan_points(scenario.grid) if points is None else points
    points = [replace(p, polarization=polarization) for p in points]
    model = build_rf_model(scenario.rf, base_dir=scenario.base_dir)
    if dut_pattern is not None:
        model = RfModel(model.config, dut_pattern, model.probe_pattern, model.reflectors,
                        aperture=model.aperture, secondary_sources=model.secondary_sources)
    dut = _nominal_dut_pose(scenario) if dut_pose is None else dut_pose
    poses = nominal_probe_poses(scenario, points)
    if isinstance(dut_pattern, TablePattern) and points:
        keep = dut_pattern.sampled(*dut_directions(dut, poses))
        points = [p for p, k in zip(points, keep) if k]
        poses = [T for T, k in zip(poses, keep) if k]
    powers = free_space_reference(model, points, dut, poses)
    return {p.index: float(v) for p, v in zip(points, powers)}


REFERENCE_AT = ("commanded", "executed")


def executed_reference_powers(scenario: Scenario, records, points,
                              polarization: str = CO_POLARIZATION,
                              frames: RunFrames | None = None) -> dict[int, float]:
    """The free-space reference at the *executed* probe poses: forward kinematics of each
    point's journaled joints (its last record that has them) in the nominal scene, i.e. the
    lab's kinematics and bracket; a point without joints keeps its commanded pose. This removes
    the robot's placement error from the comparison (position compensation), not the rig's.
    ``frames``: the run's recorded frames (default: built from the nominal cell)."""
    frames = build_run_frames(scenario, records) if frames is None else frames
    points = [replace(p, polarization=polarization) for p in points]
    joints = {r.index: r.q_rad for r in records
              if r.q_rad is not None and r.polarization == polarization}
    poses = [frames.probe_pose(joints[p.index]) if p.index in joints else T
             for p, T in zip(points, nominal_probe_poses(scenario, points))]
    model = build_rf_model(scenario.rf, base_dir=scenario.base_dir)
    powers = free_space_reference(model, points, frames.dut_pose, poses)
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
        remove_stale_temps(run_dir)  # a killed writer's: their process is gone
        note = (f"dropped a torn last line ({state.dropped_bytes} bytes)"
                if state.dropped_bytes else None)
        return OpenedJournal(state.journal, state.done_keys, True, note)
    copies = _mesh_copies(scenario, run_dir)  # refused before the run directory is touched
    journal = Journal.create(run_dir, scenario.text, scenario.hash, meta)
    for source, target in copies:
        write_bytes_atomic(target, read_mesh_bytes(source))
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
    layout = RunLayout(Path(run_dir))
    contents = read_journal(layout.journal)
    records = contents.records
    points = journaled_points(scenario.grid, records)  # the grid and any points refine added
    frames = run_frames(layout.run_dir, scenario, records)
    executed = reference is None and reference_at == "executed"
    references = _references(scenario, records, points, frames, reference, external, executed)
    reference = references[CO_POLARIZATION]
    if not external:
        write_reference_csv(layout.reference, [(p.phi_deg, p.theta_deg, p.radius_m)
                                               for p in points],
                            [reference[p.index] for p in points])
    export_scan_csv(records, layout.scan_csv)
    completeness = check_completeness(records, expected_indices(scenario.grid, records),
                                      scenario.grid.polarizations)
    metrics = compute_scan_metrics(records, reference, expected=len(points),
                                   dynamic_range_db=scenario.analysis.dynamic_range_db)
    source = _reference_source(external, executed, reference_source)
    convergence = radius_convergence(records, scenario.analysis.convergence_threshold_db
                                     if convergence_threshold_db is None
                                     else convergence_threshold_db)
    summary = _polarization_summary(scenario, records, references, len(points))
    result = metrics.to_json_dict() | {"completeness": completeness.to_json_dict()}
    result |= {"reference": source,
               "radius_convergence": convergence.to_json_dict() if convergence else None}
    if summary is not None:
        result["polarization"] = summary.to_json_dict()
    # Peak direction and -3 dB widths per radius, measured and reference (cheap: numpy cuts).
    result["beam"] = [b.to_json_dict() for b in beam_comparisons(
        records, reference, references.get(PHI_READING))]
    write_run_dataset(layout.run_dir, scenario, records, points, references, external,
                      reference_source=source, convergence=convergence)
    write_json_atomic(layout.metrics, result)
    if write_plots:
        write_report(layout.run_dir, ReportInputs(
            records, reference, metrics, scenario.name, load_meta(layout.run_dir),
            completeness=completeness, object_effect=object_rf_effect(scenario, frames.dut_pose),
            base_points=scenario.grid.point_count if scenario.grid.refine else None,
            polarization=summary, reference_source=source, convergence=convergence,
            settings=MeasurementSettings.of(scenario), phi_reference=references.get(PHI_READING),
            ties=contents.ties, tie_drift_db_max=scenario.health.tie_drift_db_max))
    return result


def _references(scenario: Scenario, records, points, frames: RunFrames, reference: dict | None,
                external: bool, executed: bool) -> dict[str, dict]:
    """Per polarization: the co-polar reference is the run's (the twin's when none is given);
    the others are the twin's, with the probe rolled (an external reference file is co-polar
    only, so an external run has none for them)."""
    def twin(polarization: str) -> dict[int, float]:
        if executed:
            return executed_reference_powers(scenario, records, points, polarization, frames)
        return reference_powers(scenario, points, polarization, dut_pose=frames.dut_pose)

    co = twin(CO_POLARIZATION) if reference is None else reference
    return {CO_POLARIZATION: co} | {p: {} if external else twin(p)
                                    for p in scenario.grid.polarizations if p != CO_POLARIZATION}


def _reference_source(external: bool, executed: bool, reference_source: dict | None) -> dict:
    """The reference's file, type and description, as metrics.json, run.nc and the report name
    it."""
    source = dict(TWIN_REFERENCE) if not external else dict(reference_source or {
        "file": "(not named)", "type": "external", "description": "external reference"})
    if executed:
        source["description"] = ("the twin's free-space reference at the executed probe poses "
                                 "(forward kinematics of the journaled joints)")
    if not external:
        source["reference_at"] = "executed" if executed else "commanded"
    return source


def _polarization_summary(scenario: Scenario, records, references: dict[str, dict],
                          expected: int):
    """A dual-polarization run's co-/cross-polar summary (None for a single polarization)."""
    if len(scenario.grid.polarizations) < 2:
        return None
    by_index = {p: resolve_reference(records, ref) if p == CO_POLARIZATION else ref
                for p, ref in references.items()}  # an external one may be by coordinates
    return polarization_summary(records, by_index, expected, -scenario.rf.cross_pol_floor_db)


def object_rf_effect(scenario: Scenario, dut_pose=None) -> ObjectEffect | None:
    """The noise-free twin with minus without the objects' RF roles at the nominal probe poses
    (None when no object has one): what the report shows of a fascia or a drone arm.
    ``dut_pose``: T_world_dut (default: the nominal cell's, built for it)."""
    plates = rf_plates(scenario.rig, scenario.rf)
    if not plates:
        return None
    points = scan_points(scenario.grid)
    dut = _nominal_dut_pose(scenario) if dut_pose is None else dut_pose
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
    from raptar_twin.analysis.dataset import build_dataset, write_dataset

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
             **_acquisition_attrs(scenario)}
    if len(polarizations) > 1:
        attrs |= {"co_polarization": CO_POLARIZATION,
                  "declared_cross_polar_discrimination_db": -scenario.rf.cross_pol_floor_db}
    dataset = build_dataset(records, planned,
                            {k: v for k, v in by_key.items() if v is not None}, attrs,
                            [(p.index, p.phi_deg, p.theta_deg, p.radius_m) for p in points],
                            polarizations)
    return write_dataset(dataset, RunLayout(run_dir).dataset)


def _acquisition_attrs(scenario: Scenario) -> dict:
    """How the analyzer measured: what a reader needs to judge a reading's noise and bias."""
    a = scenario.acquisition
    return {"frequency_hz": scenario.rf.freq_hz, "center_freq_hz": a.center_freq_hz,
            "span_hz": a.span_hz, "rbw_hz": a.rbw_hz, "vbw_hz": a.vbw_hz,
            "sweep_points": a.sweep_points, "dwell": a.dwell, "dwell_s": a.dwell_s,
            **({"dwell_min_s": a.dwell_min_s, "dwell_max_s": a.dwell_max_s}
               if a.dwell == "adaptive" else {})}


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
    path = RunLayout(Path(run_dir)).metrics
    try:
        metrics = json.loads(read_input_bytes(path, MAX_METRICS_BYTES, what="metrics file")
                             .decode("utf-8"))
    except FileNotFoundError:
        raise ScenarioError(str(path), "-", "missing; run the report of this run first") from None
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise ScenarioError(str(path), "-", f"invalid JSON: {exc}") from None
    if not isinstance(metrics, dict):
        raise ScenarioError(str(path), "-", "expected a JSON object")
    return metrics
