"""The ``raptar-twin`` commands of one campaign and its run directory: validate, plan, run,
report, compare, export, station, status, preflight.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from raptar_twin.cli.inputs import checked_planner, station_of
from raptar_twin.cli.output import (
    announce,
    emit_json,
    fmt_duration,
    fmt_value,
    print_table,
    progress_callback,
)
from raptar_twin.cli.stop_signals import StopBetweenPoints, interrupted
from raptar_twin.errors import (
    InstrumentError,
    RobotFault,
    ScanStopped,
    ScenarioError,
    StorageError,
)
from raptar_twin.exit_codes import EXIT_FAULT, EXIT_OK, EXIT_OTHER
from raptar_twin.files import refuse_foreign_entries
from raptar_twin.run_layout import RunLayout


def cmd_validate(args: argparse.Namespace) -> int:
    from raptar_twin.rf.model import check_pattern_files
    from raptar_twin.scenario.grid import scan_points
    from raptar_twin.scenario.loader import load_scenario

    scenario = load_scenario(args.scenario)
    check_pattern_files(scenario.rf, scenario.base_dir)
    points = scan_points(scenario.grid)
    pols = scenario.grid.polarizations
    both = f" x {len(pols)} polarizations ({', '.join(pols)})" if len(pols) > 1 else ""
    print(f"{args.scenario}: ok: scenario {scenario.name!r}, {len(points)} points{both}, "
          f"{len(scenario.grid.shells)} shell(s), riser {'on' if scenario.rig.riser else 'off'}")
    return EXIT_OK


def cmd_plan(args: argparse.Namespace) -> int:
    from raptar_twin.campaign.dry_run import plan
    from raptar_twin.scenario.loader import load_scenario

    scenario = load_scenario(args.scenario)
    progress, bar = progress_callback("plan", args.json)
    with bar:
        summary = plan(scenario, planner=checked_planner(args.planner), progress=progress)
    if args.json:
        emit_json(summary)  # full precision
    else:
        print(f"plan {scenario.name}:")
        print_table({k: v for k, v in summary.items() if k not in ("scenario", "sampling")})
        print(f"  {'sampling':>20}  {_sampling_line(summary['sampling'])}")
    return EXIT_OK


def _sampling_line(s: dict) -> str:
    verdict = "resolves the DUT" if s["resolves"] else "does NOT resolve the DUT"
    return (f"grid {verdict}: {s['reason']} (minimum sphere {s['min_sphere_radius_m'] * 1e3:.1f} mm "
            f"from the {s['min_sphere_from']}); probe within {s['radial_tolerance_m'] * 1e3:.2f} mm "
            f"radially, {s['tangential_tolerance_m'] * 1e6:.1f} um tangentially for "
            f"{s['amplitude_error_db']:g} dB")


def cmd_run(args: argparse.Namespace) -> int:
    from raptar_twin.campaign.provenance import command_line_invocation
    from raptar_twin.campaign.run import run_campaign
    from raptar_twin.scenario.loader import load_scenario

    station = station_of(args)
    scenario = load_scenario(args.scenario)
    if args.profile is not None:
        from raptar_twin.scenario.as_built import apply_profile_file

        scenario = apply_profile_file(scenario, args.profile)
    options = _run_options(args, station, scenario.name)
    args.resume_hint = ResumeHint(args.scenario, Path(options.out))
    stop = StopBetweenPoints()
    try:
        with stop.installed():
            result = run_campaign(scenario, options=options, announce=announce,
                                  stop=stop.request,
                                  invocation=command_line_invocation(args.command_line))
    except (RobotFault, InstrumentError) as exc:
        raise type(exc)(f"{exc} ({_after_failure(args.resume_hint, options.out)})") from exc
    except StorageError as exc:
        if not str(args.resume_hint):  # nothing was written yet: there is no journal to resume
            raise StorageError(exc.path, f"{exc.problem}; "
                               f"{_after_failure(args.resume_hint, options.out)}") from exc
        raise StorageError(exc.path, f"{exc.problem}; the journal is intact: free space, then "
                           f"resume with {args.resume_hint}") from exc
    except ScanStopped as exc:
        return interrupted(args, f"{stop.signal_name} ({exc})", stop.exit_code)
    for note in result.notes:
        print(f"note: {note}", file=sys.stderr)
    summary = result.summary
    if not summary["measured"]:
        print(f"error: {scenario.source}: the run measured no valid point "
              f"({result.completeness.summary()}); see {RunLayout(result.run_dir).report}",
              file=sys.stderr)
        return EXIT_OTHER
    if args.json:
        emit_json(summary)
    else:
        print(f"run {summary['scenario']}: {result.completeness.summary()}")
        print_table({k: v for k, v in summary.items() if k != "scenario"})
        print(f"report: {RunLayout(result.run_dir).report}")
    return EXIT_OK


class ResumeHint:
    """The command that resumes a run, as text once its journal exists; before that (a
    backend that failed to open, a signal during start-up) there is nothing to resume and the
    text is empty."""

    def __init__(self, scenario: str, run_dir: Path) -> None:
        self.scenario, self.run_dir = scenario, run_dir

    def __str__(self) -> str:
        if not RunLayout(self.run_dir).journal.is_file():
            return ""
        return f"raptar-twin run {self.scenario} --resume {self.run_dir}"


def _run_options(args: argparse.Namespace, station, scenario_name: str):
    """The run's options from its flags and the station (robot, analyzer, runs root)."""
    from raptar_twin.campaign.run import default_run_dir
    from raptar_twin.campaign.run_options import RunOptions

    resume = args.resume is not None
    out = args.resume if resume else (args.out or default_run_dir(scenario_name,
                                                                  station.runs_root))
    return RunOptions(out=out, resume=resume, seed=args.seed, day=args.day,
                      robot=station.robot, analyzer=station.analyzer, rrd=not args.no_rrd,
                      view=args.view, serve_viewer=args.serve_viewer,
                      progress=False if args.json else None)


def cmd_report(args: argparse.Namespace) -> int:
    from raptar_twin.campaign.run import report_run

    run_dir = Path(args.run_dir)
    run = report_run(run_dir, args.reference, reference_type=args.reference_type,
                     min_reference_coverage=args.min_reference_coverage,
                     convergence_threshold_db=args.convergence_threshold_db,
                     reference_at=args.reference_at)
    metrics = run.metrics
    for note in run.notes:
        print(note)
    print(f"{RunLayout(run_dir).report}: mae {fmt_value(metrics.get('mae_db'))} dB, "
          f"rho {fmt_value(metrics.get('pearson'))}, coverage {fmt_value(metrics.get('coverage'))}")
    convergence = metrics.get("radius_convergence")
    if convergence is not None:
        radius = convergence["convergence_radius_m"]
        print(f"radius convergence (MAE < {convergence['threshold_db']:g} dB): "
              + (f"from r = {radius * 100:g} cm" if radius is not None
                 else "not converged within the measured radii"))
    return EXIT_OK


def cmd_compare(args: argparse.Namespace) -> int:
    from raptar_twin.analysis.metrics import repeat_scan_mae
    from raptar_twin.campaign.journal import read_journal

    a, b = Path(args.run_a), Path(args.run_b)
    for run in (a, b):
        if not RunLayout(run).journal.exists():
            raise ScenarioError(str(run), RunLayout.JOURNAL,
                                "missing; not a raptar-twin run directory")
    comparison = repeat_scan_mae(read_journal(RunLayout(a).journal).records,
                                 read_journal(RunLayout(b).journal).records,
                                 label_a=str(a), label_b=str(b))
    out = comparison.to_json_dict()
    if args.json:
        emit_json(out)
    else:
        print(f"repeat-scan MAE {fmt_value(out['mae_db'])} dB over {out['points_compared']} points")
    return EXIT_OK


def cmd_export(args: argparse.Namespace) -> int:
    from raptar_twin.analysis.export import EXPORT_FORMATS, export_dataset
    from raptar_twin.campaign.run import open_run

    run = open_run(args.run_dir)
    if not args.out:  # into the run directory: never through a link out of it
        refuse_foreign_entries(run.run_dir)
    out = Path(args.out) if args.out else \
        run.run_dir / "export" / f"{run.scenario.name}{EXPORT_FORMATS.get(args.format, '')}"
    written = export_dataset(run.dataset, args.format, out, radius_m=args.radius_m,
                             source=str(run.run_dir))
    print(f"{written}: {args.format} export of {run.run_dir}")
    return EXIT_OK


def cmd_station(args: argparse.Namespace) -> int:
    station = station_of(args)
    if args.json:
        emit_json(station.to_json_dict())
        return EXIT_OK
    print(f"station file: {station.file or '(none: --station FILE or $RAPTAR_STATION)'}")
    for key, source in station.sources.items():
        print(f"  {key:<10} {getattr(station, key):<40} ({source})")
    return EXIT_OK


def cmd_status(args: argparse.Namespace) -> int:
    from raptar_twin.campaign.status import run_status
    from raptar_twin.records import point_label

    st = run_status(args.run_dir)
    if args.json:
        emit_json(st.to_json_dict())
        return EXIT_OK
    print(f"{st.run_dir}: {st.scenario}: {_status_state(st)}")
    if st.exit_status is not None:
        code = "" if st.exit_code is None else f", exit code {st.exit_code}"
        print(f"  sessions {st.sessions}, the last one {st.exit_status}{code}")
    print(f"  points   {st.settled} of {st.points} settled, {st.measured} measured valid")
    print(f"  lab time {fmt_duration(st.lab_elapsed_s)} elapsed, about {fmt_duration(st.lab_left_s)} "
          f"left (wall about {fmt_duration(st.wall_left_s)})")
    if st.last is not None:
        r = st.last
        power = "-" if r.power_dbm is None else f"{r.power_dbm:.2f} dBm"
        print(f"  last     point {point_label(r.scan_key)} (phi {r.phi_deg:g}, theta "
              f"{r.theta_deg:g} deg): "
              f"{r.status}, {power}, {r.wall_time_utc}")
    print(f"  faults   {len(st.faults)}")
    for r in st.faults[-5:]:
        print(f"    point {point_label(r.scan_key)} at lab {r.lab_time_s:.0f} s: {r.reason}")
    return EXIT_OK


def _status_state(st) -> str:
    """The one-word-and-a-hint state of a run: a process that holds it is still working on it
    (scanning, or writing the report after its session recorded its end)."""
    if st.running:
        return "running" if st.exit_status in (None, "running") else \
            f"{st.exit_status}; writing run.nc, metrics and the report"
    if st.finished:
        return "finished"
    if st.exit_status == "killed":
        return "killed or crashed without recording its end (resume it)"
    return "stopped (resume it)"


def cmd_preflight(args: argparse.Namespace) -> int:
    from raptar_twin.campaign.preflight import run_preflight
    from raptar_twin.scenario.loader import load_scenario

    station = station_of(args)
    scenario = load_scenario(args.scenario)
    progress, bar = progress_callback("plan", args.json)
    with bar:
        report = run_preflight(scenario, station.robot, station.analyzer, timeout_s=args.timeout,
                               progress=progress)
    if args.json:
        emit_json(report.to_json_dict())
    else:
        for line in report.lines():
            print(line)
    failed = report.failed
    if any(c.category in ("robot", "analyzer") for c in failed):
        return EXIT_FAULT
    return EXIT_OTHER if failed else EXIT_OK


def _after_failure(resume_hint, out) -> str:
    """What a stopped run tells its user to do: resume it, or that nothing was created."""
    return str(resume_hint) or f"no run directory was created at {out}"
