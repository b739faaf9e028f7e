"""A whole campaign as one call: :func:`run_campaign` (new or resumed) and :func:`open_run`.

The orchestration the CLI, the studies, the HIL tests and a notebook share. It takes a
:class:`~raptar_twin.backends.bench.Bench` (or builds one from backend addresses), opens the run
directory's journal, lets the scan controller drive the backends with the observers watching,
then writes the exports, metrics and report. It neither prints nor exits: faults propagate as
:class:`~raptar_twin.errors.RobotFault` / :class:`~raptar_twin.errors.InstrumentError` with the
journal intact, and anything worth telling the user comes back in :attr:`RunResult.notes`.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

from raptar_twin.backends.bench import TWIN, Bench, build_bench
from raptar_twin.backends.protocols import ScanObserver
from raptar_twin.campaign import rundir
from raptar_twin.campaign.journal import (
    JOURNAL_NAME,
    META_NAME,
    SCENARIO_NAME,
    check_new_run,
    check_resumable,
    load_meta,
    read_journal,
)
from raptar_twin.campaign.order import order_meta, stored_order, visiting_order
from raptar_twin.campaign.refine import expected_indices, journaled_points
from raptar_twin.errors import (
    InstrumentError,
    RaptarError,
    RobotFault,
    ScanStopped,
    ScenarioError,
)
from raptar_twin.records import (
    Completeness,
    PointRecord,
    check_completeness,
    utc_now_iso,
)
from raptar_twin.scenario.spec import Scenario, load_scenario

if TYPE_CHECKING:
    from matplotlib.figure import Figure

RUNS_ROOT = "runs"
RRD_NAME = "run.rrd"
#: The keys of ``run --json`` (and of :attr:`RunResult.summary`), in order.
SUMMARY_KEYS: tuple[str, ...] = (
    "scenario", "points", "measured", "coverage", "mae_db", "rmse_db", "std_db", "pearson",
    "snr_db", "max_prx_dbm", "peak_theta_deg", "peak_phi_deg", "min_abs_db", "median_abs_db",
    "max_abs_db", "planning_median_ms", "planning_p95_ms", "wall_s", "estimated_lab_s", "run_dir",
)


@dataclass(frozen=True)
class RunResult:
    """A run directory read back: its scenario, journal records, metrics and meta.

    ``wall_s`` is the wall time of the scan when this result comes from :func:`run_campaign`
    (None from :func:`open_run`); ``lab_s`` is the lab timeline at the last record (simulated on
    the twin). ``notes`` are one-line remarks (e.g. a torn journal line dropped on resume).
    """

    run_dir: Path
    scenario: Scenario
    records: tuple[PointRecord, ...]
    metrics: dict[str, Any]
    meta: dict[str, Any]
    lab_s: float
    wall_s: float | None = None
    notes: tuple[str, ...] = ()

    @property
    def completeness(self) -> Completeness:
        return check_completeness(self.records, expected_indices(self.scenario.grid,
                                                                 self.records))

    @property
    def summary(self) -> dict[str, Any]:
        """The ``run --json`` object (:data:`SUMMARY_KEYS`)."""
        out = {key: self.metrics.get(key) for key in SUMMARY_KEYS}
        out.update(scenario=self.scenario.name, wall_s=self.wall_s, estimated_lab_s=self.lab_s,
                   run_dir=str(self.run_dir))
        return out

    @property
    def dataset(self) -> Any:
        """``run.nc`` of the run directory as an ``xarray.Dataset``: the labelled array of every
        grid point (see :mod:`raptar_twin.analysis.dataset`)."""
        from raptar_twin.analysis.dataset import DATASET_NAME, open_dataset

        path = self.run_dir / DATASET_NAME
        if not path.exists():
            raise ScenarioError(str(path), "-", "missing; run `raptar-twin report` on this run "
                                "directory to build it")
        return open_dataset(path)

    def figures(self) -> dict[str, Figure]:
        """The report's plots as matplotlib Figures, keyed by their file stem."""
        from raptar_twin.analysis.metrics import compute_scan_metrics
        from raptar_twin.analysis.report import report_figures

        reference = rundir.reference_powers(self.scenario)
        metrics = compute_scan_metrics(self.records, reference,
                                       expected=len(journaled_points(self.scenario.grid,
                                                                     self.records)))
        return report_figures(self.records, reference, metrics)


def default_run_dir(scenario_name: str, root: str | Path = RUNS_ROOT) -> Path:
    """``runs/<scenario>-<UTC time>``: the run directory when none is given."""
    return Path(root) / f"{scenario_name}-{time.strftime('%Y%m%dT%H%M%SZ', time.gmtime())}"


def open_run(run_dir: str | Path) -> RunResult:
    """Read a run directory (finished or not) without changing it; a journal that fails the
    reader's checks (checksums, coordinates against the grid) is refused."""
    run_dir = Path(run_dir)
    meta = load_meta(run_dir)
    scenario = load_scenario(run_dir / SCENARIO_NAME)
    if meta.get("scenario_hash") != scenario.hash:
        raise ScenarioError(str(run_dir / SCENARIO_NAME), "scenario_hash",
                            "the scenario copy does not match meta.json")
    records = read_journal(run_dir / JOURNAL_NAME, grid=scenario.grid).records
    metrics_path = run_dir / rundir.METRICS_NAME
    metrics = rundir.load_metrics(run_dir) if metrics_path.exists() else {}
    return RunResult(run_dir, scenario, records, metrics, meta, _lab_end_s(records))


def report_run(run_dir: str | Path, reference_csv: str | Path | None = None, *,
               min_reference_coverage: float = 1.0) -> RunResult:
    """Recompute scan.csv, metrics.json, the plots and report.md of a run directory, optionally
    against an external reference CSV, which must cover at least ``min_reference_coverage`` of
    the measured points. Everything is checked (meta, the scenario copy's hash, the journal,
    the reference file and its coverage) before anything is rewritten."""
    from raptar_twin.analysis.reference_csv import load_reference_csv

    run = open_run(run_dir)
    reference, notes = None, ()
    if reference_csv is not None:
        reference = load_reference_csv(reference_csv)
        matched, measured = _check_reference_coverage(run.records, reference, str(reference_csv),
                                                      min_reference_coverage)
        notes = (f"{reference_csv}: covers {matched} of {measured} measured points",)
    metrics = rundir.finish_run(run.run_dir, run.scenario, reference=reference,
                                external=reference is not None)
    return RunResult(run.run_dir, run.scenario, run.records, metrics, run.meta, run.lab_s,
                     notes=notes)


def reference_coverage(records: Iterable[PointRecord],
                       reference: dict[tuple[float, float, float], float]) -> tuple[int, int]:
    """(measured points the reference has a power for, measured points)."""
    measured = [r for r in records if r.valid]
    return sum(r.key in reference for r in measured), len(measured)


def _check_reference_coverage(records, reference, source: str,
                              minimum: float) -> tuple[int, int]:
    """(matched, measured) when the reference covers enough of the measured points."""
    if not 0.0 <= minimum <= 1.0:
        raise ScenarioError("<report>", "min_reference_coverage",
                            f"must be in [0, 1], got {minimum!r}")
    matched, measured = reference_coverage(records, reference)
    if measured == 0 or matched / measured < minimum or matched == 0:
        raise ScenarioError(source, "rows", f"covers {matched} of the run's {measured} measured "
                            f"points; at least {minimum:.0%} of them needed "
                            "(min_reference_coverage)")
    return matched, measured


def _lab_end_s(records: Iterable[PointRecord]) -> float:
    return max((r.lab_time_s for r in records), default=0.0)


def run_campaign(scenario: Scenario, bench: Bench | None = None, *, out: str | Path | None = None,
                 resume: bool = False, seed: int = 0, day: int = 0, robot: str = TWIN,
                 analyzer: str = TWIN, rrd: bool = True, view: bool = False,
                 serve_viewer: bool = False, announce: Callable[[str], None] | None = None,
                 observers: Iterable[ScanObserver] = (), progress: bool | None = None,
                 stop: threading.Event | None = None) -> RunResult:
    """Run ``scenario`` into ``out`` (default :func:`default_run_dir`) and return the result.

    ``bench``: the backends to drive; when None they are built from ``robot`` / ``analyzer``
    (``"twin"``, ``"franka://HOST"``, a VISA resource) with ``seed`` and ``day`` and closed at
    the end (a bench passed in stays open: its owner closes it). ``resume``: continue the run in
    ``out``; its seed and day come from its meta.json, the twin restarts where the last
    measurement left the arm. ``rrd``: write ``run.rrd`` (twin only); ``view``: also stream to a
    live rerun viewer; ``serve_viewer``: serve the recording to viewers that connect over the
    network (a gRPC server and a web viewer; twin only), whose addresses go to ``announce``
    before the scan starts. ``progress``: a progress bar (None: when someone watches, see
    :mod:`raptar_twin.campaign.observers`). ``stop``: when set (from another thread, a signal
    handler), the scan stops before its next point with :class:`~raptar_twin.errors.ScanStopped`
    and the journal intact.
    """
    run_dir = Path(out) if out is not None else default_run_dir(scenario.name)
    if resume and out is None:
        raise ScenarioError("<run>", "out", "resuming needs the run directory to continue")
    owned = bench is None
    if owned:
        seed, day, q_init, lab_start_s = _resume_point(run_dir, seed, day) if resume \
            else (seed, day, None, 0.0)
        bench = build_bench(scenario, robot=robot, analyzer=analyzer, seed=seed, day=day,
                            q_init_rad=q_init, lab_start_s=lab_start_s)
    try:
        wall_s, lab_s, notes = _scan(scenario, bench, run_dir, resume=resume, seed=seed, day=day,
                                     rrd=rrd, view=view, serve_viewer=serve_viewer,
                                     announce=announce, observers=tuple(observers),
                                     progress=progress, stop=stop)
        metrics = rundir.finish_run(run_dir, scenario)
    finally:
        if owned:
            bench.close()
    records = read_journal(run_dir / JOURNAL_NAME).records
    return RunResult(run_dir, scenario, records, metrics, load_meta(run_dir), lab_s, wall_s,
                     notes)


def _resume_point(run_dir: Path, seed: int, day: int):
    """(seed, day, q_init_rad, lab_start_s) of a run to resume: the arm is still where the last
    measurement left it, the lab clock at the last record."""
    meta = load_meta(run_dir)
    previous = read_journal(run_dir / JOURNAL_NAME).records
    measured = [r for r in previous if r.q_rad is not None]
    return (meta.get("seed", seed), meta.get("day", day),
            measured[-1].q_rad if measured else None, _lab_end_s(previous))


def _scan(scenario: Scenario, bench: Bench, run_dir: Path, *, resume: bool, seed: int, day: int,
          rrd: bool, view: bool, observers: tuple[ScanObserver, ...], progress: bool | None,
          serve_viewer: bool = False, announce: Callable[[str], None] | None = None,
          stop: threading.Event | None = None):
    """The scan loop inside the run directory; returns (wall_s, lab_s, notes)."""
    from raptar_twin.campaign.controller import ScanController
    from raptar_twin.campaign.observers import ScanProgress
    from raptar_twin.motion.planner import MotionPlanner

    reference = rundir.reference_powers(scenario)
    # Every refusal (a finished run, another scenario, a run in progress) before any file is
    # touched; the recorder then comes before the journal, so that a viewer that cannot start
    # leaves no half-made run directory.
    if resume:
        previous = check_resumable(run_dir, scenario.hash)
        points = stored_order(scenario, previous, str(run_dir / META_NAME))
    else:
        check_new_run(run_dir)
        points = visiting_order(scenario)
    # With [grid.refine] the budget counts too: status and the progress bar show an upper bound.
    planned = len(points) + (scenario.grid.refine.budget_points if scenario.grid.refine else 0)
    meta = {"scenario": scenario.name, "points": planned, "seed": seed, "day": day,
            "backends": bench.description, "rig": bench.rig, "versions": rundir.versions(),
            "started_utc": utc_now_iso(), **order_meta(scenario, points)}
    recorder = _recorder(bench, run_dir, rrd, view, serve_viewer, reference) \
        if (rrd or view or serve_viewer) else None
    if recorder is not None and recorder.served_urls is not None and announce is not None:
        grpc_url, web_url = recorder.served_urls
        announce(f"viewer: open {web_url} in a browser, or run `rerun --connect {grpc_url}`")
    opened = rundir.open_journal(scenario, run_dir, meta, resume)
    if bench.faults is not None:  # faults already met in an earlier session do not fire again
        bench.faults.replay(opened.journal.records)
    notes = (f"{run_dir}: {opened.note}",) if opened.note else ()
    bar = ScanProgress(planned, len(opened.done), bench.clock, enabled=progress)
    watching: list[ScanObserver] = [bar, *bench.observers, *observers]
    if recorder is not None:
        for record in opened.journal.records:  # a resumed run.rrd starts over: replay
            recorder.on_point(record, None)
        watching.append(recorder)
    controller = ScanController(scenario, points, MotionPlanner(scenario, seed=seed),
                                bench.robot, bench.analyzer, bench.clock, opened.journal,
                                watching, probe_position=bench.probe_position_m
                                if bench.pose_source is not None else None, stop=stop)
    try:
        outcome = controller.run(skip=opened.done)
        if scenario.grid.refine is not None:
            outcome = _refine(scenario, controller, opened.journal, stop, outcome.wall_s)
    except (RobotFault, InstrumentError) as exc:
        raise type(exc)(f"{exc}; the journal is intact: resume the run in {run_dir}") from exc
    finally:
        bar.close()
        opened.journal.close()
        if recorder is not None:
            recorder.close()
    return outcome.wall_s, outcome.lab_time_s, notes


def _refine(scenario: Scenario, base: Any, journal: Any, stop: threading.Event | None,
            wall_before_s: float):
    """``[grid.refine]`` after the base grid: one added point at a time, each chosen from the
    journal so far and measured by the same controller as any grid point."""
    from raptar_twin.campaign.controller import ScanController, ScanOutcome
    from raptar_twin.campaign.refine import expected_indices, next_refinement

    t_wall = time.perf_counter()
    while (point := next_refinement(scenario.grid, journal.records)) is not None:
        if stop is not None and stop.is_set():
            raise ScanStopped(f"stopped before added point {point.index} on request")
        ScanController(scenario, (point,), base.planner, base.robot, base.analyzer, base.clock,
                       journal, base.observers, probe_position=base.probe_position,
                       stop=stop).run(configure=False)
    records = journal.records
    completeness = check_completeness(records, expected_indices(scenario.grid, records))
    return ScanOutcome(records, completeness.complete, completeness.summary(),
                       base.clock.now_s(), wall_before_s + time.perf_counter() - t_wall)


def _recorder(bench: Bench, run_dir: Path, rrd: bool, view: bool, serve_viewer: bool,
              reference: dict[int, float]):
    """The rerun recorder of a simulated bench (None for a real arm), created before the run
    directory's files: a viewer that cannot start must not leave a half-made run directory."""
    if bench.physics is None:
        if serve_viewer:
            raise ScenarioError("<run>", "serve_viewer", "the recording is made of the twin's "
                                "physics; with a real arm there is nothing to serve")
        return None
    from raptar_twin.campaign.viz import RerunRecorder

    created = not run_dir.exists()
    run_dir.mkdir(parents=True, exist_ok=True)
    try:
        recorder = RerunRecorder(bench.physics.model, run_dir / RRD_NAME if rrd else None,
                                 spawn_viewer=view, serve_viewer=serve_viewer,
                                 reference=reference)
    except RaptarError:
        if created and not any(run_dir.iterdir()):
            run_dir.rmdir()
        raise
    bench.physics.add_state_listener(recorder.state_callback())
    return recorder
