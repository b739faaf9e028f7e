"""``raptar-twin`` command line: parses arguments, calls the library, prints, maps exit codes.

Exit codes: 0 ok, 2 bad input, 3 robot/instrument fault, 4 a regression band violated (``check``),
130 / 143 stopped by SIGINT / SIGTERM, 1 anything else. Bad input is one line
on stderr, ``error: <file>: <field.path>: <problem>``, never a traceback. Results go to stdout
(``--json``: one JSON object as the last line); progress and notes go to stderr. Every command
takes ``-v`` / ``--log-level LEVEL`` and ``--log-file FILE``: the library's log (the campaign's
steps at INFO, the analyzer's SCPI exchange at DEBUG) goes to the file, or to stderr (WARNING
by default, so normal output stays clean).
"""

from __future__ import annotations

import argparse
import contextlib
import json
import logging
import signal
import sys
import threading
from collections.abc import Callable, Sequence
from dataclasses import asdict
from pathlib import Path

from raptar_twin.errors import (
    InstrumentError,
    RaptarError,
    RobotFault,
    ScanStopped,
    ScenarioError,
)

EXIT_OK, EXIT_OTHER, EXIT_BAD_INPUT, EXIT_FAULT, EXIT_BANDS = 0, 1, 2, 3, 4
EXIT_SIGINT, EXIT_SIGTERM = 128 + signal.SIGINT, 128 + signal.SIGTERM  # 130, 143
CLI = "<command line>"
SELFTEST_SCENARIO = "selftest_corner_reflector"
LOG_LEVELS = ("DEBUG", "INFO", "WARNING", "ERROR", "CRITICAL")
LOG_FORMAT = "%(asctime)s.%(msecs)03dZ %(levelname)s %(name)s: %(message)s"
LOG_DATE_FORMAT = "%Y-%m-%dT%H:%M:%S"
LIBRARY_LOGGER = "raptar_twin"
log = logging.getLogger(__name__)


def _emit_json(obj: dict) -> None:
    print(json.dumps(obj, sort_keys=False))


def _fmt(value) -> str:
    if isinstance(value, float):
        return f"{value:.3f}"
    return "-" if value is None else str(value)


def _out_dir(given: str | None, prefix: str) -> Path:
    from raptar_twin.campaign.run import default_run_dir

    return Path(given) if given else default_run_dir(prefix)


def _checked_planner(name: str | None) -> str | None:
    from raptar_twin.scenario.spec import resolve_planner_name

    if name is None:
        return None
    try:
        return resolve_planner_name(name)
    except ValueError as exc:
        raise ScenarioError(CLI, "--planner", str(exc)) from None


def _progress_callback(desc: str, quiet: bool):
    """A ``progress(done, total)`` callback on one tqdm bar, and the bar (to close)."""
    from raptar_twin.campaign.observers import ProgressBar

    bar = ProgressBar(0, desc=desc, enabled=False if quiet else None)
    return bar.step_to, bar


# --- commands ---------------------------------------------------------------------------------

def cmd_validate(args: argparse.Namespace) -> int:
    from raptar_twin.scenario.grid import scan_points
    from raptar_twin.scenario.spec import load_scenario

    scenario = load_scenario(args.scenario)
    points = scan_points(scenario.grid)
    pols = scenario.grid.polarizations
    both = f" x {len(pols)} polarizations ({', '.join(pols)})" if len(pols) > 1 else ""
    print(f"{args.scenario}: ok: scenario {scenario.name!r}, {len(points)} points{both}, "
          f"{len(scenario.grid.shells)} shell(s), riser {'on' if scenario.rig.riser else 'off'}")
    return EXIT_OK


def cmd_plan(args: argparse.Namespace) -> int:
    from raptar_twin.campaign.dry_run import plan
    from raptar_twin.scenario.spec import load_scenario

    scenario = load_scenario(args.scenario)
    progress, bar = _progress_callback("plan", args.json)
    with bar:
        summary = plan(scenario, planner=_checked_planner(args.planner), progress=progress)
    if args.json:
        _emit_json(summary)
    else:
        for key, value in summary.items():
            if key != "sampling":
                print(f"{key:>22}: {value}")
        print(f"{'sampling':>22}: {_sampling_line(summary['sampling'])}")
    return EXIT_OK


def _sampling_line(s: dict) -> str:
    verdict = "resolves the DUT" if s["resolves"] else "does NOT resolve the DUT"
    return (f"grid {verdict}: {s['reason']} (minimum sphere {s['min_sphere_radius_m'] * 1e3:.1f} mm "
            f"from the {s['min_sphere_from']}); probe within {s['radial_tolerance_m'] * 1e3:.2f} mm "
            f"radially, {s['tangential_tolerance_m'] * 1e6:.1f} um tangentially for "
            f"{s['amplitude_error_db']:g} dB")


def _announce(line: str) -> None:
    print(line, file=sys.stderr, flush=True)


def cmd_run(args: argparse.Namespace) -> int:
    from raptar_twin.campaign.provenance import command_line_invocation
    from raptar_twin.campaign.run import default_run_dir, run_campaign
    from raptar_twin.scenario.spec import load_scenario

    station = _station(args)
    scenario = load_scenario(args.scenario)
    if args.profile is not None:
        from raptar_twin.scenario.as_built import apply_profile_file

        scenario = apply_profile_file(scenario, args.profile)
    resume = args.resume is not None
    out = args.resume if resume else (args.out or default_run_dir(scenario.name,
                                                                  station.runs_root))
    args.resume_hint = f"raptar-twin run {args.scenario} --resume {out}"
    stop = _StopBetweenPoints()
    try:
        with stop.installed():
            result = run_campaign(scenario, out=out, resume=resume, seed=args.seed, day=args.day,
                                  robot=station.robot, analyzer=station.analyzer,
                                  rrd=not args.no_rrd, view=args.view,
                                  serve_viewer=args.serve_viewer, announce=_announce,
                                  progress=False if args.json else None, stop=stop.event,
                                  invocation=command_line_invocation(args.command_line))
    except (RobotFault, InstrumentError) as exc:
        raise type(exc)(f"{exc} ({args.resume_hint})") from exc
    except ScanStopped as exc:
        return _interrupted(args, f"{stop.signal_name} ({exc})", stop.exit_code)
    for note in result.notes:
        print(f"note: {note}", file=sys.stderr)
    summary = result.summary
    if not summary["measured"]:
        print(f"error: {scenario.source}: the run measured no valid point "
              f"({result.completeness.summary()}); see {result.run_dir / 'report.md'}",
              file=sys.stderr)
        return EXIT_OTHER
    if args.json:
        _emit_json(summary)
    else:
        print(f"run {summary['scenario']}: {result.completeness.summary()}")
        for key, value in summary.items():
            if key != "scenario":
                print(f"  {key:>20}  {_fmt(value)}")
    return EXIT_OK


def cmd_bench_planners(args: argparse.Namespace) -> int:
    from raptar_twin.motion.planner_comparison import bench_planners
    from raptar_twin.scenario.spec import load_scenario

    scenarios = [load_scenario(p) for p in args.scenarios]
    names = [_checked_planner(n.strip()) for n in args.planners.split(",") if n.strip()] \
        if args.planners else ["RRTConnect", "BITstar", "PRMstar"]
    rows = bench_planners(scenarios, names, timeout_s=args.timeout_s, max_points=args.max_points)
    if args.json:
        _emit_json({"rows": [r.to_json_dict() for r in rows]})
    else:
        print(f"{'planner':<14}{'mean s':>10}{'median s':>10}{'success':>9}{'path rad':>10}")
        for r in rows:
            print(f"{r.planner:<14}{_fmt(r.time_mean_s):>10}{_fmt(r.time_median_s):>10}"
                  f"{r.success_rate:>9.1%}{_fmt(r.path_length_rad_mean):>10}")
    return EXIT_OK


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
    print(f"{run_dir / 'report.md'}: mae {_fmt(metrics.get('mae_db'))} dB, "
          f"rho {_fmt(metrics.get('pearson'))}, coverage {_fmt(metrics.get('coverage'))}")
    convergence = metrics.get("radius_convergence")
    if convergence is not None:
        radius = convergence["convergence_radius_m"]
        print(f"radius convergence (MAE < {convergence['threshold_db']:g} dB): "
              + (f"from r = {radius * 100:g} cm" if radius is not None
                 else "not converged within the measured radii"))
    return EXIT_OK


def cmd_compare(args: argparse.Namespace) -> int:
    from raptar_twin.analysis.metrics import repeat_scan_mae
    from raptar_twin.campaign.journal import JOURNAL_NAME, read_journal

    a, b = Path(args.run_a), Path(args.run_b)
    for run in (a, b):
        if not (run / JOURNAL_NAME).exists():
            raise ScenarioError(str(run), JOURNAL_NAME, "missing; not a raptar-twin run directory")
    comparison = repeat_scan_mae(read_journal(a / JOURNAL_NAME).records,
                                 read_journal(b / JOURNAL_NAME).records,
                                 label_a=str(a), label_b=str(b))
    out = comparison.to_json_dict()
    if args.json:
        _emit_json(out)
    else:
        print(f"repeat-scan MAE {_fmt(out['mae_db'])} dB over {out['points_compared']} points")
    return EXIT_OK


def _duration(seconds: float | None) -> str:
    if seconds is None:
        return "-"
    minutes, secs = divmod(int(round(seconds)), 60)
    hours, minutes = divmod(minutes, 60)
    return f"{hours}h{minutes:02d}m" if hours else f"{minutes}m{secs:02d}s"


def cmd_replay(args: argparse.Namespace) -> int:
    from raptar_twin.studies.replay import replay_run

    if not args.flag_sigma > 0:
        raise ScenarioError(CLI, "--flag-sigma", f"must be > 0, got {args.flag_sigma!r}")
    result = replay_run(args.run_dir, profile=args.profile, flag_sigma=args.flag_sigma)
    summary = result.summary()
    if args.json:
        _emit_json(summary)
    else:
        print(f"replay {summary['scenario']} ({summary['points']} points, as-built from "
              f"{summary['as_built_from']}): residual mean {summary['mean_residual_db']:+.3f} dB, "
              f"MAE {summary['mae_db']:.3f} dB, RMS {summary['rms_db']:.3f} dB; planned poses "
              f"MAE {summary['mae_planned_db']:.3f} dB; probe pose deviation up to "
              f"{summary['position_deviation_mm_max']:.3f} mm / "
              f"{summary['angle_deviation_deg_max']:.3f} deg")
        flagged = ", ".join(map(str, summary["flagged"])) or "none"
        print(f"beyond {summary['flag_sigma']:g} sigma (noise model "
              f"{summary['sigma_db_median']:.3f} dB): {flagged}")
        print(f"{Path(args.run_dir) / 'replay.csv'}")
    return EXIT_OK


def cmd_calibrate(args: argparse.Namespace) -> int:
    from raptar_twin.studies.calibrate import (
        DEFAULT_GROUPS,
        calibrate_runs,
        estimates_markdown,
    )

    groups = DEFAULT_GROUPS if args.params is None else \
        [g.strip() for g in args.params.split(",") if g.strip()]
    progress = None if args.json else (lambda line: print(line, file=sys.stderr, flush=True))
    result = calibrate_runs(args.run_dirs, groups=groups, out=args.out, progress=progress)
    for warning in result.warnings:
        print(f"warning: {warning}", file=sys.stderr)
    if args.json:
        _emit_json(result.to_json_dict())
    else:
        print(estimates_markdown(result))
        print(f"{result.points} points: residual RMS {result.rms_before_db:.3f} -> "
              f"{result.rms_after_db:.3f} dB, MAE {result.mae_before_db:.3f} -> "
              f"{result.mae_after_db:.3f} dB, chi2/dof {result.chi2_per_dof:.2f}")
        print(result.profile_path)
    return EXIT_OK


def cmd_export(args: argparse.Namespace) -> int:
    from raptar_twin.analysis.export import EXPORT_FORMATS, export_dataset
    from raptar_twin.campaign.run import open_run

    run = open_run(args.run_dir)
    out = Path(args.out) if args.out else \
        run.run_dir / "export" / f"{run.scenario.name}{EXPORT_FORMATS.get(args.format, '')}"
    written = export_dataset(run.dataset, args.format, out, radius_m=args.radius_m,
                             source=str(run.run_dir))
    print(f"{written}: {args.format} export of {run.run_dir}")
    return EXIT_OK


def cmd_station(args: argparse.Namespace) -> int:
    station = _station(args)
    if args.json:
        _emit_json(station.to_json_dict())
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
        _emit_json(st.to_json_dict())
        return EXIT_OK
    state = "running" if st.running else "finished" if st.finished else \
        "killed or crashed without recording its end (resume it)" \
        if st.exit_status == "killed" else "stopped (resume it)"
    print(f"{st.run_dir}: {st.scenario}: {state}")
    if st.exit_status is not None:
        code = "" if st.exit_code is None else f", exit code {st.exit_code}"
        print(f"  sessions {st.sessions}, the last one {st.exit_status}{code}")
    print(f"  points   {st.settled} of {st.points} settled, {st.measured} measured valid")
    print(f"  lab time {_duration(st.lab_elapsed_s)} elapsed, about {_duration(st.lab_left_s)} "
          f"left (wall about {_duration(st.wall_left_s)})")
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


def cmd_serve_analyzer(args: argparse.Namespace,
                       stop_event: threading.Event | None = None) -> int:
    from raptar_twin.backends.pxa.emulator import standalone_emulator
    from raptar_twin.backends.pxa.server import serve_analyzer

    if not 0 <= args.port <= 65535:
        raise ScenarioError(CLI, "--port", f"must be in 0..65535, got {args.port}")
    try:
        server = serve_analyzer(standalone_emulator(args.seed), args.host, args.port)
    except OSError as exc:  # busy port, unknown host, no permission
        raise ScenarioError(CLI, "--host/--port", f"cannot listen on {args.host}:{args.port}: "
                            f"{exc.strerror or exc}") from None
    print(server.resource_string, flush=True)
    stop = stop_event if stop_event is not None else threading.Event()
    try:
        while not stop.wait(0.2):
            pass
    except KeyboardInterrupt:
        pass
    finally:
        server.close()
    return EXIT_OK


def cmd_preflight(args: argparse.Namespace) -> int:
    from raptar_twin.campaign.preflight import run_preflight
    from raptar_twin.scenario.spec import load_scenario

    station = _station(args)
    scenario = load_scenario(args.scenario)
    progress, bar = _progress_callback("plan", args.json)
    with bar:
        report = run_preflight(scenario, station.robot, station.analyzer, timeout_s=args.timeout,
                               progress=progress)
    if args.json:
        _emit_json(report.to_json_dict())
    else:
        for line in report.lines():
            print(line)
    failed = report.failed
    if any(c.category in ("robot", "analyzer") for c in failed):
        return EXIT_FAULT
    return EXIT_OTHER if failed else EXIT_OK


def cmd_reproduce(args: argparse.Namespace) -> int:
    from raptar_twin.studies.reproduce import ReproduceOptions, run_reproduce
    from raptar_twin.studies.reproduce_report import (
        held_out_markdown,
        tables_markdown,
        targets_markdown,
    )

    out_dir = _out_dir(args.out, "reproduce")
    progress, bar = _progress_callback("reproduce", args.json)
    with bar:
        result = run_reproduce(out_dir, ReproduceOptions(
            scenario_dir=args.scenario_dir, n_intra=args.intra, n_days=args.days,
            n_manual=args.manual, n_draws=args.draws, seed=args.seed, day=args.day,
            scheduler=args.scheduler, workers=args.workers, profiles=args.profiles),
            progress=progress)
    if args.json:
        held = result.held_out
        _emit_json({"out_dir": str(out_dir), "targets": [asdict(t) for t in result.targets],
                    "missed": sum(not t.ok for t in result.targets),
                    "held_out": None if held is None else {
                        "twin_rms_db": held.twin_rms_db, "baseline_rms_db": held.baseline_rms_db,
                        "beats_baseline": held.beats_baseline, "spearman": held.spearman}})
    else:
        print(tables_markdown(result))
        print()
        print(targets_markdown(result.targets))
        print()
        print(held_out_markdown(result.held_out, result.automated))
        print(f"\n{out_dir / 'reproduce.md'}")
    return EXIT_OK


def cmd_sweep(args: argparse.Namespace) -> int:
    from raptar_twin.scenario.impairments import PROFILES
    from raptar_twin.scenario.spec import load_scenario
    from raptar_twin.studies.sweep import SweepOptions, budget_table_markdown, run_sweep

    scenario = load_scenario(args.scenario)
    extra, profile = None, args.profile
    if profile.endswith(".toml") or Path(profile).is_file():
        from raptar_twin.scenario.as_built import (
            check_same_rig,
            load_profile_file,
            profile_overlay,
        )

        calibrated = load_profile_file(profile)  # the lab profile around the calibrated rig
        check_same_rig(scenario, calibrated, f"scenario {scenario.name!r}")
        extra, profile = profile_overlay(calibrated, scenario), "semi_anechoic_lab"
    if profile not in PROFILES:
        from raptar_twin.errors import unknown_choice

        raise ScenarioError(CLI, "--profile", unknown_choice("profile", profile, PROFILES))
    groups = None if not args.impairments else \
        [g.strip() for g in args.impairments.split(",") if g.strip()]
    out_dir = _out_dir(args.out, f"sweep-{scenario.name}")
    progress, bar = _progress_callback("sweep", args.json)
    with bar:
        result = run_sweep(scenario, SweepOptions(
            samples=args.samples, seed=args.seed, profile=PROFILES[profile],
            groups=None if groups is None else tuple(groups), extra=extra,
            scheduler=args.scheduler, workers=args.workers), out_dir=out_dir, progress=progress)
    if args.json:
        _emit_json({"scenario": result.scenario, "profile": result.profile,
                    "samples": result.samples, "seed": result.seed,
                    "rows": [asdict(r) for r in result.rows], "out_dir": str(out_dir)})
    else:
        print(budget_table_markdown(result.rows))
        print(f"\n{out_dir / 'sweep.md'}, {out_dir / 'sweep.png'}")
    return EXIT_OK


def cmd_dwell_study(args: argparse.Namespace) -> int:
    from raptar_twin.scenario.spec import load_scenario
    from raptar_twin.studies.dwell import DwellStudyOptions, dwell_table_markdown, run_dwell_study

    scenario = load_scenario(args.scenario)
    lists = {}
    for flag, text in (("--dwells", args.dwells), ("--adaptive-min-s", args.adaptive_min_s)):
        try:
            lists[flag] = [float(d) for d in text.split(",") if d.strip()] if text else []
        except ValueError:
            raise ScenarioError(CLI, flag, f"must be comma-separated seconds, got "
                                f"{text!r}") from None
    out_dir = _out_dir(args.out, f"dwell-study-{scenario.name}")
    progress, bar = _progress_callback("dwell-study", args.json)
    with bar:
        result = run_dwell_study(scenario, DwellStudyOptions(
            dwells_s=tuple(lists["--dwells"]), adaptive=not args.no_adaptive,
            adaptive_min_s=tuple(lists["--adaptive-min-s"]), seeds=args.seeds, seed=args.seed,
            day=args.day, scheduler=args.scheduler, workers=args.workers), out_dir=out_dir,
            progress=progress)
    if args.json:
        _emit_json({"scenario": result.scenario, "seeds": result.seeds, "seed": result.seed,
                    "day": result.day, "rows": [asdict(r) for r in result.rows],
                    "out_dir": str(out_dir)})
    else:
        print(dwell_table_markdown(result.rows))
        print(f"\n{out_dir / 'dwell_study.md'}, {out_dir / 'dwell_study.png'}")
    return EXIT_OK


def cmd_selftest(args: argparse.Namespace) -> int:
    """Exit 0 when the peak is where expected, 1 when not."""
    from raptar_twin.scenario.spec import load_scenario
    from raptar_twin.studies.selftest import run_selftest

    scenario = load_scenario(args.scenario)
    result, run_dir = run_selftest(scenario, out=args.out, seed=args.seed, day=args.day)
    if args.json:
        _emit_json(asdict(result) | {"run_dir": str(run_dir)})
    else:
        print(f"selftest {scenario.name}: {result.message}")
        print(f"selftest {scenario.name}: {result.bracket_message}")
    return EXIT_OK if result.ok else EXIT_OTHER


def cmd_check(args: argparse.Namespace) -> int:
    """Exit 0 when every band holds, 4 when any is violated."""
    from raptar_twin.scenario.spec import load_scenario
    from raptar_twin.studies import check

    scenarios = [load_scenario(s) for s in args.scenarios]
    out_dir = _out_dir(args.out, "check")
    if args.suggest:
        for scenario in scenarios:
            bands = check.suggest(scenario, out_dir, seeds=args.seeds, day=args.day,
                                  workers=args.workers)
            print(f"# {scenario.name}: [expect] bands from noise seeds 0-{args.seeds - 1}")
            print(check.bands_toml(bands), end="")
        return EXIT_OK
    if args.accept and not args.baseline:
        raise ScenarioError(CLI, "--accept", "needs --baseline DIR (where to store the runs)")
    result = check.run_check(scenarios, out_dir, seed=args.seed, day=args.day,
                             baseline=None if args.accept else args.baseline,
                             workers=args.workers, scheduler=args.scheduler)
    for line in check.table_lines(result):
        print(line)
    if args.junit:
        check.write_junit(result, args.junit)
    if args.accept:
        if not result.ok:
            print(f"not accepted: {len(result.failed)} band(s) violated", file=sys.stderr)
            return EXIT_BANDS
        print(f"accepted as baseline: {check.accept_baseline(result, scenarios, args.baseline)}")
    return EXIT_OK if result.ok else EXIT_BANDS


# --- parser -----------------------------------------------------------------------------------

def _logging_options(parser: argparse.ArgumentParser) -> argparse.ArgumentParser:
    """-v / --log-level / --log-file, on the main parser and on every command (defaults
    suppressed, so a value given before the command is not reset by the command's parser)."""
    parser.add_argument("-v", "--verbose", action="count", default=argparse.SUPPRESS,
                        help="log the campaign's steps (-v: INFO) and the analyzer's SCPI "
                        "exchange (-vv: DEBUG)")
    parser.add_argument("--log-level", default=argparse.SUPPRESS, metavar="LEVEL",
                        help=f"log level: {', '.join(LOG_LEVELS)} (default WARNING)")
    parser.add_argument("--log-file", default=argparse.SUPPRESS, metavar="FILE",
                        help="append the log to FILE (stderr then shows warnings only)")
    return parser


_COMMON = _logging_options(argparse.ArgumentParser(add_help=False))


def _add(sub, name: str, func: Callable[[argparse.Namespace], int], help: str,
         *, json_flag: bool = True) -> argparse.ArgumentParser:
    p = sub.add_parser(name, help=help, parents=[_COMMON])
    p.set_defaults(func=func)
    if json_flag:
        p.add_argument("--json", action="store_true", help="one JSON object as the last line")
    return p


def _add_station(p: argparse.ArgumentParser) -> None:
    p.add_argument("--station", default=None, metavar="FILE",
                   help="station file (robot, analyzer, runs_root); default $RAPTAR_STATION")


def _add_backends(p: argparse.ArgumentParser) -> None:
    p.add_argument("--robot", default=None, help="twin | franka://HOST (default: the station's, "
                   "else twin)")
    p.add_argument("--analyzer", default=None, help="twin | VISA resource string (default: the "
                   "station's, else twin)")
    _add_station(p)


def _station(args: argparse.Namespace):
    from raptar_twin.campaign.station import resolve_station

    return resolve_station(args.station, {k: getattr(args, k, None)
                                          for k in ("robot", "analyzer")})


def _add_dask(p: argparse.ArgumentParser) -> None:
    p.add_argument("--scheduler", default=None, metavar="ADDRESS", help="Dask scheduler address")
    p.add_argument("--workers", type=int, default=None, help="LocalCluster workers (default 2)")


def _campaign_commands(sub) -> None:
    p = _add(sub, "validate", cmd_validate, "check a scenario file", json_flag=False)
    p.add_argument("scenario", help="scenario file or shipped scenario name")

    p = _add(sub, "plan", cmd_plan, "IK + planning for every point, no measurement")
    p.add_argument("scenario")
    p.add_argument("--planner", default=None)

    p = _add(sub, "run", cmd_run, "run a measurement campaign (twin by default)")
    p.add_argument("scenario")
    p.add_argument("--out", default=None, help="run directory (default runs/<scenario>-<UTC>)")
    p.add_argument("--seed", type=int, default=0, help="noise seed (repeat scans: change it)")
    p.add_argument("--day", type=int, default=0,
                   help="twin calibration draw: same day = same as-built rig")
    p.add_argument("--resume", default=None, metavar="RUN_DIR")
    _add_backends(p)
    p.add_argument("--view", action="store_true", help="open the rerun viewer live")
    p.add_argument("--serve-viewer", action="store_true",
                   help="serve the live recording to a browser or `rerun --connect` elsewhere "
                   "(a lab PC without a display); prints the URLs")
    p.add_argument("--no-rrd", action="store_true", help="skip the rerun recording")
    p.add_argument("--profile", default=None, metavar="FILE",
                   help="a calibrated profile (raptar-twin calibrate): the twin's as-built rig")

    p = _add(sub, "report", cmd_report, "metrics, plots and report.md of a run directory",
             json_flag=False)
    p.add_argument("run_dir")
    p.add_argument("--reference", default=None, metavar="FILE",
                   help="power CSV (phi_deg,theta_deg,radius_m,power_dbm), another run's "
                   "run.nc, or the DUT's far field: CST ASCII, HFSS CSV or .ffd, pattern CSV")
    p.add_argument("--reference-type", default="auto", metavar="TYPE",
                   help="auto (detected; default), power-csv, run-nc, cst, hfss-csv, hfss-ffd, "
                   "pattern-csv")
    p.add_argument("--min-reference-coverage", type=float, default=1.0, metavar="FRACTION",
                   help="least fraction of the measured points the reference must cover (1.0)")
    p.add_argument("--convergence-threshold-db", type=float, default=None, metavar="DB",
                   help="radius convergence: MAE between adjacent radii counted as no change "
                   "(default: the scenario's [analysis] convergence_threshold_db, 0.5)")
    p.add_argument("--reference-at", default="commanded", choices=("commanded", "executed"),
                   help="the twin's reference at the grid's commanded probe poses (default) or "
                   "at the executed ones (forward kinematics of the journaled joints)")

    p = _add(sub, "station", cmd_station, "the effective robot, analyzer and runs root (and "
             "where each comes from)")
    _add_station(p)

    p = _add(sub, "status", cmd_status, "progress, ETA, last point and faults of a run "
             "(also while it runs)")
    p.add_argument("run_dir")

    p = _add(sub, "export", cmd_export, "the measured pattern as NetCDF, power CSV or CST "
             "far-field ASCII", json_flag=False)
    p.add_argument("run_dir")
    p.add_argument("--format", required=True, choices=("netcdf", "csv", "cst"))
    p.add_argument("--out", default=None, help="file to write (default RUN_DIR/export/"
                   "<scenario>.nc|.csv|.txt)")
    p.add_argument("--radius-m", type=float, default=None,
                   help="the radius to export (cst; needed when the run has several)")

    p = _add(sub, "compare", cmd_compare, "repeat-scan MAE between two runs")
    p.add_argument("run_a")
    p.add_argument("run_b")

    p = _add(sub, "replay", cmd_replay, "the twin at a run's executed joints: predicted power, "
             "residuals, pose deviation, points beyond the noise model")
    p.add_argument("run_dir")
    p.add_argument("--profile", default=None, metavar="FILE",
                   help="a calibrated profile (default: the as-built values the run's scenario "
                   "states)")
    p.add_argument("--flag-sigma", type=float, default=3.0, metavar="K",
                   help="flag residuals beyond K sigma of the noise model (3)")

    p = _add(sub, "calibrate", cmd_calibrate, "fit the as-built rig to measured runs and write "
             "a calibrated profile")
    p.add_argument("run_dirs", nargs="+", metavar="RUN_DIR")
    p.add_argument("--out", default=None, metavar="FILE",
                   help="profile file (default RUN_DIR/calibrated_profile.toml, first run)")
    p.add_argument("--params", default=None, metavar="GROUPS",
                   help="comma-separated: chain_level, bracket_translation, bracket_rotation, "
                   "dut_offset, dut_pattern_scale (default: all but dut_pattern_scale)")

    p = _add(sub, "preflight", cmd_preflight, "lab-day checks before the first real motion")
    p.add_argument("scenario")
    _add_backends(p)
    p.add_argument("--timeout", type=float, default=5.0, help="connection timeout (s)")


def _tool_commands(sub) -> None:
    p = _add(sub, "bench-planners", cmd_bench_planners, "Table III analogue over scenarios' targets")
    p.add_argument("scenarios", nargs="+")
    p.add_argument("--planners", default=None,
                   help="comma-separated (default RRTConnect,BITstar,PRMstar)")
    p.add_argument("--timeout-s", type=float, default=2.0)
    p.add_argument("--max-points", type=int, default=None, help="first N points per scenario")

    p = _add(sub, "serve-analyzer", cmd_serve_analyzer, "serve a virtual PXA over raw SCPI/TCP",
             json_flag=False)
    p.add_argument("--host", default="127.0.0.1")
    p.add_argument("--port", type=int, default=0)
    p.add_argument("--seed", type=int, default=0)


def _study_commands(sub) -> None:
    p = _add(sub, "reproduce", cmd_reproduce, "the paper's Tables V-VII on the twin, both profiles")
    p.add_argument("--out", default=None, help="output directory (default runs/reproduce-<UTC>)")
    p.add_argument("--scenario-dir", default=None,
                   help="where the table4_*.toml live (default: the shipped scenarios)")
    p.add_argument("--intra", type=int, default=3, help="intra-day scans per configuration")
    p.add_argument("--days", type=int, default=3, help="days per configuration (incl. the first)")
    p.add_argument("--manual", type=int, default=2, help="manual-profile scans per configuration")
    p.add_argument("--draws", type=int, default=10,
                   help="as-built bracket draws, each with the whole automated protocol")
    p.add_argument("--profile", action="append", default=[], metavar="FILE", dest="profiles",
                   help="a calibrated profile (raptar-twin calibrate) for the configurations on "
                   "its rig; repeat for other rigs")
    p.add_argument("--seed", type=int, default=0, help="first noise seed")
    p.add_argument("--day", type=int, default=0, help="first day seed")
    _add_dask(p)

    p = _add(sub, "sweep", cmd_sweep, "Monte-Carlo uncertainty budget on Dask")
    p.add_argument("scenario")
    p.add_argument("--samples", type=int, required=True, help="campaigns per configuration")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--profile", default="semi_anechoic_lab",
                   help="semi_anechoic_lab | manual_probe_station | a calibrated profile FILE "
                   "(semi_anechoic_lab around the calibrated as-built rig)")
    p.add_argument("--impairments", default=None,
                   help="comma-separated impairment groups (default: all of the profile)")
    _add_dask(p)
    p.add_argument("--out", default=None, help="output directory (default runs/sweep-...)")

    p = _add(sub, "dwell-study", cmd_dwell_study, "lab time and accuracy of fixed dwells and "
             "the adaptive dwell, on Dask")
    p.add_argument("scenario")
    p.add_argument("--dwells", default="1,2,5,10,20", help="fixed dwells in s, comma-separated "
                   "(default 1,2,5,10,20; empty: none)")
    p.add_argument("--no-adaptive", action="store_true", help="leave out the adaptive dwell")
    p.add_argument("--adaptive-min-s", default="", help="more adaptive settings with these "
                   "dwell_min_s, comma-separated")
    p.add_argument("--seeds", type=int, default=3, help="noise seeds per setting (>= 2)")
    p.add_argument("--seed", type=int, default=0, help="first noise seed")
    p.add_argument("--day", type=int, default=0, help="the as-built day of every run")
    _add_dask(p)
    p.add_argument("--out", default=None, help="output directory (default runs/dwell-study-...)")

    p = _add(sub, "check", cmd_check, "run scenarios on the twin and judge their [expect] bands "
             "(exit 4 when any is violated)", json_flag=False)
    p.add_argument("scenarios", nargs="+")
    p.add_argument("--baseline", default=None, metavar="DIR",
                   help="compare each run with the accepted run of the same scenario in DIR")
    p.add_argument("--accept", action="store_true",
                   help="store these runs as the baseline in --baseline DIR (when all bands hold)")
    p.add_argument("--junit", default=None, metavar="FILE", help="write a JUnit XML report")
    p.add_argument("--suggest", action="store_true",
                   help="propose [expect] bands from --seeds noise seeds instead of checking")
    p.add_argument("--seeds", type=int, default=5, help="noise seeds for --suggest")
    p.add_argument("--seed", type=int, default=0, help="noise seed of the checked run")
    p.add_argument("--day", type=int, default=0, help="twin calibration draw")
    p.add_argument("--out", default=None, help="where the runs go (default runs/check-<UTC>)")
    _add_dask(p)

    p = _add(sub, "selftest", cmd_selftest, "corner-reflector self-test: is the peak where expected?")
    p.add_argument("scenario", nargs="?", default=SELFTEST_SCENARIO)
    p.add_argument("--out", default=None, help="run directory")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--day", type=int, default=0)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="raptar-twin", description=__doc__.splitlines()[0])
    _logging_options(parser)
    sub = parser.add_subparsers(dest="command", required=True)
    _campaign_commands(sub)
    _tool_commands(sub)
    _study_commands(sub)
    return parser


class _StopBetweenPoints:
    """SIGINT / SIGTERM during a scan: the first one lets the point in progress finish and stops
    before the next (a half-measured point is never journaled); a second one stops at once."""

    def __init__(self) -> None:
        self.event = threading.Event()
        self.signal_name, self.exit_code = "", EXIT_OTHER

    def _handle(self, signum, frame) -> None:
        if self.event.is_set():  # asked twice: do not wait for the point
            raise KeyboardInterrupt() if signum == signal.SIGINT else Terminated()
        self.signal_name = signal.Signals(signum).name
        self.exit_code = EXIT_SIGINT if signum == signal.SIGINT else EXIT_SIGTERM
        self.event.exit_code = self.exit_code  # recorded in meta.json as the stop's exit code
        self.event.set()
        print(f"\n{self.signal_name}: stopping after the point in progress (again: at once)",
              file=sys.stderr)

    @contextlib.contextmanager
    def installed(self):
        try:
            previous = {s: signal.signal(s, self._handle) for s in (signal.SIGINT, signal.SIGTERM)}
        except ValueError:  # not the main thread (an embedding application): no handlers
            yield
            return
        try:
            yield
        finally:
            for s, handler in previous.items():
                signal.signal(s, handler)


class Terminated(Exception):
    """SIGTERM, turned into an exception so the run unwinds (journal closed, servers stopped)."""

    stop_exit_code = EXIT_SIGTERM  # what meta.json records for a run it stops


def _raise_terminated(signum, frame) -> None:
    raise Terminated()


def _interrupted(args: argparse.Namespace, what: str, code: int) -> int:
    hint = getattr(args, "resume_hint", None)
    tail = f"; the journal is intact: resume with {hint}" if hint else ""
    print(f"\nerror: interrupted by {what}{tail}", file=sys.stderr)
    return code


def _log_level(args: argparse.Namespace) -> int:
    name = getattr(args, "log_level", None)
    if name is None:
        return {0: logging.WARNING, 1: logging.INFO}.get(getattr(args, "verbose", 0),
                                                         logging.DEBUG)
    if name.upper() not in LOG_LEVELS:
        from raptar_twin.errors import unknown_choice

        raise ScenarioError(CLI, "--log-level", unknown_choice("log level", name, LOG_LEVELS))
    return getattr(logging, name.upper())


def _log_file_handler(value: str) -> logging.Handler:
    """The --log-file handler, refused in one line before anything is written."""
    path = Path(value)
    if path.is_dir():
        raise ScenarioError(CLI, "--log-file", f"{value} is a directory; give a file")
    if not path.parent.is_dir():
        raise ScenarioError(CLI, "--log-file", f"{value}: directory {path.parent} does not "
                            "exist")
    try:
        return logging.FileHandler(path, mode="a", encoding="utf-8")
    except OSError as exc:
        raise ScenarioError(CLI, "--log-file", f"cannot write {value}: "
                            f"{exc.strerror or exc}") from None


@contextlib.contextmanager
def _logging(args: argparse.Namespace):
    """The library's log for one command: to --log-file at the chosen level (stderr then shows
    warnings only), else to stderr. Undone afterwards, so main() can be called again."""
    import time

    level = _log_level(args)
    file_value = getattr(args, "log_file", None)
    handlers: list[logging.Handler] = []
    if file_value is not None:
        handlers.append(_log_file_handler(file_value))
        handlers[-1].setLevel(level)
    console = logging.StreamHandler(sys.stderr)
    console.setLevel(logging.WARNING if file_value is not None else level)
    handlers.append(console)
    formatter = logging.Formatter(LOG_FORMAT, LOG_DATE_FORMAT)
    formatter.converter = time.gmtime  # UTC, as the journal's wall-clock stamps
    library = logging.getLogger(LIBRARY_LOGGER)
    previous_level, previous_propagate = library.level, library.propagate
    library.propagate = False  # a dependency's root handler would print the DEBUG trace too
    for handler in handlers:
        handler.setFormatter(formatter)
        library.addHandler(handler)
    library.setLevel(min(h.level for h in handlers))
    log.info("raptar-twin %s", " ".join(args.command_line))
    try:
        yield
    except BaseException as exc:
        log.info("ended by %s: %s", type(exc).__name__, exc)
        raise
    finally:
        for handler in handlers:
            library.removeHandler(handler)
            handler.close()
        library.setLevel(previous_level)
        library.propagate = previous_propagate


def main(argv: Sequence[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    args.command_line = list(sys.argv[1:] if argv is None else map(str, argv))
    try:
        signal.signal(signal.SIGTERM, _raise_terminated)
    except ValueError:  # not the main thread (an embedding application): leave SIGTERM alone
        pass
    try:
        with _logging(args):
            code = args.func(args)
            log.info("exit code %d", code)
            return code
    except ScenarioError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except (RobotFault, InstrumentError) as exc:
        print(f"error: {type(exc).__name__}: {exc}", file=sys.stderr)
        return EXIT_FAULT
    except RaptarError as exc:
        print(f"error: {type(exc).__name__}: {exc}", file=sys.stderr)
        return EXIT_OTHER
    except OSError as exc:  # e.g. a read-only or full run directory: input the tool cannot use
        where = exc.filename or "<file system>"
        print(f"error: {where}: -: {exc.strerror or exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except KeyboardInterrupt:
        return _interrupted(args, "SIGINT", EXIT_SIGINT)
    except Terminated:
        return _interrupted(args, "SIGTERM", EXIT_SIGTERM)


if __name__ == "__main__":
    sys.exit(main())
