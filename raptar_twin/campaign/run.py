"""A whole campaign as one call: :func:`run_campaign` (new or resumed) and :func:`open_run`.

The orchestration the CLI, the studies, the HIL tests and a notebook share. It takes a
:class:`~raptar_twin.backends.campaign_backends.Bench` (or builds one from backend addresses), opens the run
directory's journal, lets the scan controller drive the backends with the observers watching,
then writes the exports, metrics and report. It neither prints nor exits: faults propagate as
:class:`~raptar_twin.errors.RobotFault` / :class:`~raptar_twin.errors.InstrumentError` with the
journal intact, and anything worth telling the user comes back in :attr:`RunResult.notes`.
"""

from __future__ import annotations

import logging
import math
import time
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass, replace
from pathlib import Path
from typing import TYPE_CHECKING, Any

from raptar_twin.backends.campaign_backends import Bench, build_bench
from raptar_twin.backends.protocols import ScanObserver
from raptar_twin.campaign import provenance, rundir
from raptar_twin.campaign.journal import (
    check_new_run,
    check_resumable,
    load_meta,
    read_journal,
)
from raptar_twin.campaign.order import order_meta, stored_order, visiting_order
from raptar_twin.campaign.observers import ScanProgress, progress_wanted
from raptar_twin.campaign.refine import expected_indices, journaled_points
from raptar_twin.campaign.report_reference import ReportReference
from raptar_twin.campaign.run_lock import RunLock
from raptar_twin.campaign.run_options import RunOptions
from raptar_twin.campaign.station import RUNS_ROOT
from raptar_twin.campaign.stop_request import StopSignal
from raptar_twin.errors import (
    InstrumentError,
    RaptarError,
    RobotFault,
    ScanStopped,
    ScenarioError,
    StorageError,
)
from raptar_twin.files import refuse_foreign_entries, remove_stale_temps
from raptar_twin.records import (
    CO_POLARIZATION,
    Completeness,
    PointRecord,
    check_completeness,
    point_key,
)
from raptar_twin.run_layout import RunLayout
from raptar_twin.scenario.loader import load_scenario
from raptar_twin.scenario.spec import Scenario

if TYPE_CHECKING:
    from matplotlib.figure import Figure

log = logging.getLogger(__name__)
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
                                                                 self.records),
                                  self.scenario.grid.polarizations)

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
        from raptar_twin.analysis.dataset import open_dataset

        path = RunLayout(self.run_dir).dataset
        if not path.exists():
            raise ScenarioError(str(path), "-", "missing; run `raptar-twin report` on this run "
                                "directory to build it")
        return open_dataset(path)

    def figures(self) -> dict[str, Figure]:
        """The report's plots as matplotlib Figures, keyed by their file stem (with several
        radii also ``convergence``)."""
        from raptar_twin.analysis.convergence import convergence_figure
        from raptar_twin.analysis.metrics import compute_scan_metrics
        from raptar_twin.analysis.beam_series import PHI_READING
        from raptar_twin.analysis.report_figures import report_figures

        reference = rundir.reference_powers(self.scenario)
        metrics = compute_scan_metrics(
            self.records, reference,
            expected=len(journaled_points(self.scenario.grid, self.records)),
            dynamic_range_db=self.scenario.analysis.dynamic_range_db)
        # A dual-polarization run's H-plane cut shows its e_phi readings against theirs.
        phi_reference = (rundir.reference_powers(self.scenario, polarization=PHI_READING)
                         if PHI_READING in self.scenario.grid.polarizations else None)
        figures = report_figures(self.records, reference, metrics, phi_reference=phi_reference)
        convergence = self.convergence
        if convergence is not None:
            figures["convergence"] = convergence_figure(convergence)
        return figures

    @property
    def convergence(self) -> Any:
        """The radius convergence of the measured pattern at the scenario's threshold
        (``RadiusConvergence``; None for a single-radius run)."""
        from raptar_twin.analysis.convergence import radius_convergence

        return radius_convergence(self.records, self.scenario.analysis.convergence_threshold_db)


def default_run_dir(scenario_name: str, root: str | Path = RUNS_ROOT) -> Path:
    """``runs/<scenario>-<UTC time>``: the run directory when none is given."""
    return Path(root) / f"{scenario_name}-{time.strftime('%Y%m%dT%H%M%SZ', time.gmtime())}"


def open_run(run_dir: str | Path) -> RunResult:
    """Read a run directory (finished or not) without changing it; a journal that fails the
    reader's checks (checksums, coordinates against the grid) is refused."""
    run_dir = Path(run_dir)
    meta = load_meta(run_dir)
    scenario = load_scenario(RunLayout(run_dir).scenario)
    if meta.get("scenario_hash") != scenario.hash:
        raise ScenarioError(str(RunLayout(run_dir).scenario), "scenario_hash",
                            "the scenario copy does not match meta.json")
    records = read_journal(RunLayout(run_dir).journal, grid=scenario.grid).records
    metrics_path = RunLayout(run_dir).metrics
    metrics = rundir.load_metrics(run_dir) if metrics_path.exists() else {}
    return RunResult(run_dir, scenario, records, metrics, meta, _lab_end_s(records))


def report_run(run_dir: str | Path, reference: str | Path | None = None, *,
               reference_type: str = "auto", min_reference_coverage: float = 1.0,
               convergence_threshold_db: float | None = None,
               reference_at: str = "commanded") -> RunResult:
    """Recompute scan.csv, metrics.json, the plots and report.md of a run directory, optionally
    against an external reference file, which must cover at least ``min_reference_coverage``
    of the measured points.

    ``reference``: a power CSV, another run's ``run.nc``, or a far-field export (CST ASCII,
    HFSS report CSV or ``.ffd``, a pattern CSV) of the DUT, which becomes the expected
    received power at each of the run's nominal poses through the twin's free-space link
    (the scenario's probe, polarization and chain); ``reference_type`` (see
    :data:`~raptar_twin.analysis.reference_files.REFERENCE_TYPES`, ``"auto"``: detected)
    overrides the detection. ``convergence_threshold_db``: the radius-convergence threshold
    (default: the scenario's ``[analysis] convergence_threshold_db``). Everything is checked
    (meta, the scenario copy's hash, the journal, the reference file and its coverage, the
    threshold) before anything is rewritten. ``reference_at``: ``"commanded"`` (the grid
    poses) or ``"executed"`` (the twin's reference at the probe poses of the journaled joints,
    :func:`~raptar_twin.campaign.rundir.executed_reference_powers`; not with an external
    reference, which is given at the grid's coordinates)."""
    if reference_at not in rundir.REFERENCE_AT:
        raise ScenarioError("<report>", "reference_at", f"must be one of "
                            f"{', '.join(rundir.REFERENCE_AT)}, got {reference_at!r}")
    if reference_at == "executed" and reference is not None:
        raise ScenarioError("<report>", "reference_at", "executed needs the twin's reference; "
                            "an external reference is given at the grid's coordinates")

    if convergence_threshold_db is not None and not (
            isinstance(convergence_threshold_db, (int, float))
            and math.isfinite(convergence_threshold_db) and convergence_threshold_db > 0):
        raise ScenarioError("<report>", "convergence_threshold_db", "must be a finite number "
                            f"> 0 dB, got {convergence_threshold_db!r}")
    load_meta(run_dir)  # a run directory, before its tree is checked
    # A link in it: its writes would land where it points; a FIFO would block a read.
    refuse_foreign_entries(Path(run_dir))
    run = open_run(run_dir)
    chosen, notes = ReportReference(at=reference_at), ()
    if reference is not None:
        chosen, notes = _external_reference(run, reference, reference_type,
                                            min_reference_coverage)
    remove_stale_temps(run.run_dir)  # after every refusal: a killed writer's temp files
    metrics = rundir.finish_run(run.run_dir, run.scenario, reference=chosen.powers_dbm,
                                external=chosen.external, reference_source=chosen.source,
                                convergence_threshold_db=convergence_threshold_db,
                                reference_at=chosen.at)
    return RunResult(run.run_dir, run.scenario, run.records, metrics, run.meta, run.lab_s,
                     notes=notes)


def _external_reference(run: RunResult, reference: str | Path, reference_type: str,
                        min_reference_coverage: float) -> tuple[ReportReference, tuple[str, ...]]:
    """The external reference file as the report's reference (a far-field pattern through the
    twin's link at the run's nominal poses), once it covers enough of the measured points; and
    the note that says how much it covers."""
    from raptar_twin.analysis.reference_files import load_reference_file

    loaded = load_reference_file(reference, reference_type, freq_hz=run.scenario.rf.freq_hz)
    powers, why = loaded.powers_dbm, ""
    if loaded.pattern is not None:
        points = journaled_points(run.scenario.grid, run.records)
        by_index = rundir.reference_powers(run.scenario, points, dut_pattern=loaded.pattern)
        powers = {point_key(p.phi_deg, p.theta_deg, p.radius_m): by_index[p.index]
                  for p in points if p.index in by_index}
        why = f" (the pattern samples {loaded.pattern.sampled_region()} of the DUT's frame)"
    matched, measured = _check_reference_coverage(run.records, powers, str(reference),
                                                  min_reference_coverage, why)
    notes = (f"{reference}: {loaded.description}; covers {matched} of {measured} measured "
             "points",)
    return ReportReference(powers, loaded.to_json_dict()), notes


def reference_coverage(records: Iterable[PointRecord],
                       reference: dict[tuple[float, float, float], float]) -> tuple[int, int]:
    """(measured points the reference has a power for, measured points), co-polar readings."""
    measured = [r for r in records if r.valid and r.polarization == CO_POLARIZATION]
    return sum(r.key in reference for r in measured), len(measured)


def _check_reference_coverage(records, reference, source: str, minimum: float,
                              why: str = "") -> tuple[int, int]:
    """(matched, measured) when the reference covers enough of the measured points (``why``:
    what limits a reference's coverage, for the refusal)."""
    if not 0.0 <= minimum <= 1.0:
        raise ScenarioError("<report>", "min_reference_coverage",
                            f"must be in [0, 1], got {minimum!r}")
    matched, measured = reference_coverage(records, reference)
    if measured == 0 or matched / measured < minimum or matched == 0:
        raise ScenarioError(source, "rows", f"covers {matched} of the run's {measured} measured "
                            f"points{why}; at least {minimum:.0%} of them needed "
                            "(min_reference_coverage)")
    return matched, measured


def _lab_end_s(records: Iterable[PointRecord]) -> float:
    return max((r.lab_time_s for r in records), default=0.0)


def run_campaign(scenario: Scenario, bench: Bench | None = None,
                 options: RunOptions | None = None, *, observers: Iterable[ScanObserver] = (),
                 announce: Callable[[str], None] | None = None, stop: StopSignal | None = None,
                 invocation: Mapping[str, Any] | None = None, **settings: Any) -> RunResult:
    """Run ``scenario`` as ``options`` say (a :class:`RunOptions`, by default its defaults;
    keyword ``settings`` are its fields, e.g. ``out=``, ``seed=``, and override it) and return
    the result.

    ``bench``: the backends to drive; when None they are built from the options' ``robot`` /
    ``analyzer`` with its ``seed`` and ``day`` and closed at the end (a bench passed in stays
    open: its owner closes it). A resumed twin restarts where the last measurement left the
    arm. ``announce`` gets the viewer addresses of ``serve_viewer`` before the scan starts and,
    once the scan is done, a line saying what is being written (the report takes a while).
    ``observers`` watch every point. ``stop``: when set (from another thread, a signal
    handler), the scan stops before its next point with :class:`~raptar_twin.errors.ScanStopped`
    and the journal intact; a :class:`~raptar_twin.campaign.stop_request.StopRequest` names the
    exit code meta.json records for the stop (the CLI's signal handler sets 130 or 143).
    ``invocation``: what started the run, for meta.json (the CLI passes its command line); by
    default this call and its options. meta.json gets one session per start or resumption, with
    its backends, the analyzer's identity and settings read back, and how it ended (see
    :mod:`raptar_twin.campaign.provenance`).
    """
    options = replace(options or RunOptions(), **settings)
    run_dir = Path(options.out) if options.out is not None else default_run_dir(scenario.name)
    if options.resume and options.out is None:
        raise ScenarioError("<run>", "out", "resuming needs the run directory to continue")
    observers = tuple(observers)
    session = provenance.RunSession(invocation if invocation is not None else
                                    provenance.api_invocation("raptar_twin.run_campaign", {
                                        "scenario": scenario.source, "bench": bench is not None,
                                        **options.recorded_arguments(),
                                        "observers": len(observers)}))
    owned = bench is None
    if owned:
        options, q_init, lab_start_s = _resume_point(run_dir, options) if options.resume \
            else (options, None, 0.0)
        bench = build_bench(scenario, robot=options.robot, analyzer=options.analyzer,
                            seed=options.seed, day=options.day, q_init_rad=q_init,
                            lab_start_s=lab_start_s)
    try:
        job = _ScanJob(scenario, bench, run_dir, options, observers, announce, stop, session)
        records, metrics, wall_s, lab_s, notes = _session(job)
    finally:
        if owned:
            bench.close()
    return RunResult(run_dir, scenario, records, metrics, load_meta(run_dir), lab_s, wall_s,
                     notes)


def _session(job: _ScanJob):
    """The scan, the session's end and the results, all inside the run directory's lock: from
    before the first write to after the report, so that `status` elsewhere sees the run held
    while this process works on it, never a "running" session nobody holds."""
    with RunLock(job.run_dir):
        try:
            wall_s, lab_s, notes = _scan(job)
            records = read_journal(RunLayout(job.run_dir).journal).records
            # Recorded before the report, so that run.nc carries the session's end as well.
            job.session.end(provenance.exit_of(None, measured=any(r.valid for r in records)))
            _tell(job, f"{job.run_dir}: scan done; writing run.nc, metrics.json"
                  + (" and the report" if job.options.plots else ""))
            metrics = rundir.finish_run(job.run_dir, job.scenario, write_plots=job.options.plots)
        except BaseException as exc:
            _end_quietly(job.session, provenance.exit_of(exc, job.stop), exc)
            raise
    return records, metrics, wall_s, lab_s, notes


def _tell(job: _ScanJob, line: str) -> None:
    """A progress line for whoever watches the bar (the CLI prints it to stderr after the bar),
    else for the log: a captured or piped run keeps its stderr for errors."""
    watched = progress_wanted() if job.options.progress is None else job.options.progress
    if watched and job.announce is not None:
        job.announce(line)
    else:
        log.info("%s", line)


def _end_quietly(session: provenance.RunSession, exit_record: dict,
                 failure: BaseException | None = None) -> None:
    """Record a failed session's end without hiding the failure behind a second one (the same
    full disk failing meta.json as well is no news: the failure's own line says it)."""
    try:
        session.end(exit_record)
    except (OSError, RaptarError) as exc:
        same_disk = isinstance(exc, StorageError) and isinstance(failure, StorageError)
        log.log(logging.INFO if same_disk else logging.WARNING,
                "%s: could not record the session's end (%s): %s", session.run_dir,
                exit_record.get("status"), exc)


def _resume_point(run_dir: Path, options: RunOptions):
    """(options, q_init_rad, lab_start_s) of a run to resume: its seed and day from its
    meta.json, the arm still where the last measurement left it, the lab clock at the last
    record."""
    meta = load_meta(run_dir)
    previous = read_journal(RunLayout(run_dir).journal).records
    measured = [r for r in previous if r.q_rad is not None]
    resumed = replace(options, seed=meta.get("seed", options.seed),
                      day=meta.get("day", options.day))
    return resumed, measured[-1].q_rad if measured else None, _lab_end_s(previous)


@dataclass(frozen=True)
class _ScanJob:
    """One scan inside its run directory: what is scanned, on what, watched by whom."""

    scenario: Scenario
    bench: Bench
    run_dir: Path
    options: RunOptions
    observers: tuple[ScanObserver, ...]
    announce: Callable[[str], None] | None
    stop: StopSignal | None
    session: provenance.RunSession


def _scan(job: _ScanJob):
    """The scan loop inside the run directory; returns (wall_s, lab_s, notes)."""
    scenario, bench, run_dir, resume = job.scenario, job.bench, job.run_dir, job.options.resume
    points = _points_to_visit(job)
    # With [grid.refine] the budget counts too: status and the progress bar show an upper bound.
    planned = len(points) + (scenario.grid.refine.budget_points if scenario.grid.refine else 0)
    meta = _start_meta(job, points, planned)
    recorder = _announced_recorder(job)
    opened = rundir.open_journal(scenario, run_dir, meta, resume)
    try:
        if resume:
            job.session.begin_resumption(run_dir, bench.description, len(opened.done))
        else:
            job.session.begun_with(run_dir, meta)
    except BaseException:
        opened.journal.close()
        raise
    log.info("%s: %s %s, %d of %d points done, robot %s, analyzer %s", run_dir,
             "resuming" if resume else "starting", scenario.name, len(opened.done), planned,
             bench.description.get("robot"), bench.description.get("analyzer"))
    if bench.faults is not None:  # faults already met in an earlier session do not fire again
        bench.faults.replay(opened.journal.records)
    notes = (f"{run_dir}: {opened.note}",) if opened.note else ()
    bar = ScanProgress(planned, len(opened.done), bench.clock, enabled=job.options.progress)
    watching: list[ScanObserver] = [bar, *bench.observers, *job.observers]
    if recorder is not None:
        for record in opened.journal.records:  # a resumed run.rrd starts over: replay
            recorder.on_point(record, None)
        watching.append(recorder)
    try:
        outcome = _measure(job, points, opened, watching)
    except (RobotFault, InstrumentError) as exc:
        raise type(exc)(f"{exc}; the journal is intact: resume the run in {run_dir}") from exc
    finally:
        bar.close()
        opened.journal.close()
        if recorder is not None:
            recorder.close()
    return outcome.wall_s, outcome.lab_time_s, notes


def _points_to_visit(job: _ScanJob) -> tuple:
    """The points in visiting order, after every refusal (a finished run, another scenario, a
    run in progress) and before any file is touched."""
    # A link in the run directory: its writes would land where it points.
    refuse_foreign_entries(job.run_dir, top_only=not job.options.resume)
    if job.options.resume:
        previous = check_resumable(job.run_dir, job.scenario.hash)
        return tuple(stored_order(job.scenario, previous, str(RunLayout(job.run_dir).meta)))
    check_new_run(job.run_dir)
    return tuple(visiting_order(job.scenario))


def _start_meta(job: _ScanJob, points, planned: int) -> dict[str, Any]:
    """meta.json of a new run. The top level describes the start (and, once ended, the
    latest exit); ``sessions`` the start and every resumption, each with its own backends."""
    bench, options = job.bench, job.options
    first = job.session.entry("start", bench.description, 0)
    return {"scenario": job.scenario.name, "points": planned, "seed": options.seed,
            "day": options.day, "backends": bench.description, "rig": bench.rig,
            "versions": first["versions"], "project": first["project"],
            "invocation": first["invocation"], "started_utc": first["started_utc"],
            "ended_utc": None, "exit": first["exit"], "sessions": [first],
            **order_meta(job.scenario, points)}


def _announced_recorder(job: _ScanJob):
    """The rerun recorder (None when nothing records), its viewer addresses announced. It comes
    before the journal, so that a viewer that cannot start leaves no half-made run directory."""
    options = job.options
    if not (options.rrd or options.view or options.serve_viewer):
        return None
    recorder = _recorder(job.bench, job.run_dir, options,
                         rundir.reference_powers(job.scenario))
    if recorder is not None and recorder.served_urls is not None and job.announce is not None:
        grpc_url, web_url = recorder.served_urls
        job.announce(f"viewer: open {web_url} in a browser, or run `rerun --connect {grpc_url}`")
    return recorder


def _measure(job: _ScanJob, points, opened, watching: list[ScanObserver]):
    """The grid (and its refinement) measured by one controller; the scan's outcome."""
    from raptar_twin.campaign.controller import ScanController, ScanDevices, analyzer_settings
    from raptar_twin.motion.point_motion import MotionPlanner

    scenario, bench = job.scenario, job.bench
    devices = ScanDevices(bench.robot, bench.analyzer, bench.clock)
    controller = ScanController(scenario, points, MotionPlanner(scenario, seed=job.options.seed),
                                devices, opened.journal, watching,
                                probe_position=bench.probe_position_m
                                if bench.pose_source is not None else None, stop=job.stop)
    controller.watch_health(_plausibility(scenario), scenario.health.ties)
    bench.analyzer.configure(analyzer_settings(scenario))
    job.session.record_analyzer(bench.analyzer)  # its identity and the settings it reports
    outcome = controller.run(skip=opened.done, configure=False)
    if scenario.grid.refine is not None:
        outcome = _refine(scenario, controller, opened.journal, job.stop, outcome.wall_s)
    return outcome


def _refine(scenario: Scenario, base: Any, journal: Any, stop: StopSignal | None,
            wall_before_s: float):
    """``[grid.refine]`` after the base grid: one added point at a time, each chosen from the
    journal so far and measured by the same controller as any grid point."""
    from raptar_twin.campaign.controller import ScanController, ScanOutcome
    from raptar_twin.campaign.refine import expected_indices, next_refinement

    t_wall = time.perf_counter()
    while (point := next_refinement(scenario.grid, journal.records)) is not None:
        if stop is not None and stop.is_set():
            raise ScanStopped(f"stopped before added point {point.index} on request")
        added = ScanController(scenario, (point,), base.planner, base.devices, journal,
                               base.observers, probe_position=base.probe_position, stop=stop)
        added.watch_health(base.plausibility, False)  # the tie point watches the grid
        added.run(configure=False)
    records = journal.records
    completeness = check_completeness(records, expected_indices(scenario.grid, records),
                                      scenario.grid.polarizations)
    return ScanOutcome(records, completeness.complete, completeness.summary(),
                       base.clock.now_s(), wall_before_s + time.perf_counter() - t_wall)


def _plausibility(scenario: Scenario):
    """The check of each reading against the twin's prediction (None: ``[health]`` is off)."""
    if not scenario.health.plausibility:
        return None
    from raptar_twin.campaign.health import PlausibilityCheck

    return PlausibilityCheck(scenario)


def _recorder(bench: Bench, run_dir: Path, options: RunOptions, reference: dict[int, float]):
    """The rerun recorder of a simulated bench (None for a real arm), created before the run
    directory's files: a viewer that cannot start must not leave a half-made run directory."""
    if bench.physics is None:
        if options.serve_viewer:
            raise ScenarioError("<run>", "serve_viewer", "the recording is made of the twin's "
                                "physics; with a real arm there is nothing to serve")
        return None
    from raptar_twin.campaign.viz import RerunRecorder

    created = not run_dir.exists()
    run_dir.mkdir(parents=True, exist_ok=True)
    try:
        recorder = RerunRecorder(bench.physics.display_model,
                                 RunLayout(run_dir).recording if options.rrd else None,
                                 spawn_viewer=options.view, serve_viewer=options.serve_viewer,
                                 reference=reference)
    except RaptarError:
        if created and not any(run_dir.iterdir()):
            run_dir.rmdir()
        raise
    bench.physics.add_state_listener(recorder.state_callback())
    return recorder
