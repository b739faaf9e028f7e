"""A campaign's run directory around the scan loop: the journal opened or resumed, the twin's
reference, and after the scan the exports, the labelled dataset (``run.nc``), metrics and report
(``finish_run``, which ``report`` re-runs on an existing directory)."""

from __future__ import annotations

import json
import platform
import sys
from dataclasses import dataclass
from importlib import metadata
from pathlib import Path

from raptar_twin.analysis.metrics import compute_scan_metrics
from raptar_twin.analysis.reference_csv import write_reference_csv
from raptar_twin.analysis.report import ObjectEffect, write_report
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
from raptar_twin.records import check_completeness, point_key
from raptar_twin.rf import build_rf_model
from raptar_twin.rf.reference import free_space_reference
from raptar_twin.scenario.grid import nominal_probe_poses, scan_points
from raptar_twin.scenario.objects import rf_plates
from raptar_twin.scenario.spec import Scenario

REFERENCE_NAME = "reference.csv"
METRICS_NAME = "metrics.json"
_VERSIONED = ("raptar-twin", "mujoco", "numpy", "scipy", "ompl", "ruckig", "frankik", "pyvisa",
              "pyvisa-py", "rerun-sdk")


def versions() -> dict[str, str]:
    out = {"python": sys.version.split()[0], "platform": platform.platform()}
    for name in _VERSIONED:
        try:
            out[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            out[name] = "not installed"
    return out


def reference_powers(scenario: Scenario, points=None) -> dict[int, float]:
    """Idealized free-space reference at the nominal poses, keyed by scan index (of the grid,
    or of ``points``, e.g. with a run's added points)."""
    points = scan_points(scenario.grid) if points is None else points
    model = build_rf_model(scenario.rf, base_dir=scenario.base_dir)
    dut = nominal_scene(scenario.rig).dut_pose()
    powers = free_space_reference(model, points, dut, nominal_probe_poses(scenario, points))
    return {p.index: float(v) for p, v in zip(points, powers)}


@dataclass(frozen=True)
class OpenedJournal:
    journal: Journal
    done: frozenset[int]
    resumed: bool
    note: str | None  # e.g. "dropped a torn last line (57 bytes)"


def open_journal(scenario: Scenario, run_dir: Path, meta: dict, resume: bool) -> OpenedJournal:
    """A new run's journal (scenario copy and meta written first), or a resumed one."""
    if resume:
        state = Journal.resume(run_dir, scenario.hash)
        note = (f"dropped a torn last line ({state.dropped_bytes} bytes)"
                if state.dropped_bytes else None)
        return OpenedJournal(state.journal, state.done_indices, True, note)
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
               external: bool = False, write_plots: bool = True) -> dict:
    """scan.csv, metrics.json and report.md from the journal; returns the metrics.

    ``reference``: keyed by scan index or by (phi_deg, theta_deg, radius_m). By default (and
    whenever ``external`` is False) it is the twin's idealized free-space reference, which is
    also written to reference.csv.
    """
    run_dir = Path(run_dir)
    records = read_journal(run_dir / JOURNAL_NAME).records
    points = journaled_points(scenario.grid, records)  # the grid and any points refine added
    if reference is None:
        reference = reference_powers(scenario, points)
    if not external:
        write_reference_csv(run_dir / REFERENCE_NAME,
                            [(p.phi_deg, p.theta_deg, p.radius_m) for p in points],
                            [reference[p.index] for p in points])
    export_scan_csv(records, run_dir / SCAN_CSV_NAME)
    completeness = check_completeness(records, expected_indices(scenario.grid, records))
    metrics = compute_scan_metrics(records, reference, expected=len(points))
    result = metrics.to_json_dict() | {"completeness": completeness.to_json_dict()}
    write_run_dataset(run_dir, scenario, records, points, reference, external)
    write_json_atomic(run_dir / METRICS_NAME, result)
    if write_plots:
        write_report(run_dir, records, reference, metrics, scenario.name, load_meta(run_dir),
                     completeness=completeness, object_effect=object_rf_effect(scenario),
                     base_points=scenario.grid.point_count if scenario.grid.refine else None)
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


def write_run_dataset(run_dir: Path, scenario: Scenario, records, points, reference: dict,
                      external: bool) -> Path:
    """run.nc: the effective record per grid point as a labelled array (see analysis.dataset)."""
    from raptar_twin.analysis.dataset import DATASET_NAME, build_dataset, write_dataset

    by_index = {p.index: reference.get(p.index,
                                     reference.get(point_key(p.phi_deg, p.theta_deg, p.radius_m)))
                for p in points}
    planned = {p.index: T[:3, 3].tolist()
               for p, T in zip(points, nominal_probe_poses(scenario, points))}
    meta = load_meta(run_dir)
    attrs = {"title": f"raptar_twin run of {scenario.name}", "scenario": scenario.name,
             "scenario_description": scenario.description, "scenario_hash": scenario.hash,
             "reference": "external" if external else "twin free-space reference (nominal poses)",
             **{k: meta.get(k) for k in ("seed", "day", "backends", "versions", "started_utc",
                                         "journal_schema_version")},
             "frequency_hz": scenario.rf.freq_hz, "dwell_s": scenario.acquisition.dwell_s,
             "span_hz": scenario.acquisition.span_hz, "rbw_hz": scenario.acquisition.rbw_hz}
    dataset = build_dataset(records, planned,
                            {i: v for i, v in by_index.items() if v is not None}, attrs,
                            [(p.index, p.phi_deg, p.theta_deg, p.radius_m) for p in points])
    return write_dataset(dataset, run_dir / DATASET_NAME)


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
