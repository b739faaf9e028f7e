"""``raptar-twin`` command line: the only place that constructs backends.

Exit codes: 0 ok, 2 bad input, 3 robot/instrument fault, 1 anything else. Bad input is one line
on stderr, ``error: <file>: <field.path>: <problem>``, never a traceback.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from collections.abc import Callable, Sequence

from raptar_twin.errors import InstrumentError, RaptarError, RobotFault, ScenarioError

EXIT_OK, EXIT_OTHER, EXIT_BAD_INPUT, EXIT_FAULT = 0, 1, 2, 3


def _emit_json(obj: dict) -> None:
    print(json.dumps(obj, sort_keys=False))


def cmd_validate(args: argparse.Namespace) -> int:
    from raptar_twin.scenario.grid import scan_points
    from raptar_twin.scenario.spec import load_scenario

    scenario = load_scenario(args.scenario)
    points = scan_points(scenario.grid)
    print(f"{args.scenario}: ok: scenario {scenario.name!r}, {len(points)} points, "
          f"{len(scenario.grid.shells)} shell(s), riser {'on' if scenario.rig.riser else 'off'}")
    return EXIT_OK


class _Stack:
    """The backends of one run and how to tear them down."""

    def __init__(self) -> None:
        self.robot = self.analyzer = self.clock = None
        self.probe_position = None
        self.model = None
        self.observers: list = []
        self.describe: dict = {}
        self.rig: dict = {}
        self._closers: list = []

    def make_recorder(self, path, view: bool, reference=None):
        if self.model is None:
            return None
        from raptar_twin.campaign.viz import RerunRecorder

        recorder = RerunRecorder(self.model, path, spawn_viewer=view, reference=reference)
        if hasattr(self.robot, "state_listener"):
            self.robot.state_listener = recorder.state_callback()
        return recorder

    def close(self) -> None:
        for close in reversed(self._closers):
            close()
        self._closers.clear()


def _build_backends(scenario, robot: str, analyzer: str, seed: int, day: int, q_init,
                    lab_start_s: float) -> _Stack:
    """Construct the run's backends (this is the only place that does).

    ``--robot twin``: the as-built MuJoCo world under physics, simulated clock.
    ``--robot franka://HOST``: the real arm through franky, wall clock, live safety shadow; its
    measured joint state drives the virtual PXA through the twin's kinematics when
    ``--analyzer twin`` (motion rehearsal). ``--analyzer VISA_RESOURCE``: the real instrument
    (or any VISA resource), wall clock.
    """
    import numpy as np

    from raptar_twin.backends.pxa.driver import PxaAnalyzer
    from raptar_twin.campaign.rundir import rf_config
    from raptar_twin.backends.clock import SimClock, WallClock
    from raptar_twin.rf import build_rf_model

    stack = _Stack()
    hardware_robot = robot != "twin"
    if hardware_robot and not robot.startswith("franka://"):
        raise ScenarioError("<command line>", "--robot",
                            f"unknown robot backend {robot!r}; valid choices: twin, franka://HOST")
    stack.clock = SimClock(lab_start_s) if (analyzer == "twin" and not hardware_robot) \
        else WallClock()
    if hardware_robot:
        from raptar_twin.backends.franka import franka_from_url
        from raptar_twin.backends.measured_pose import MeasuredPoseSource
        from raptar_twin.cell.scene import nominal_scene

        scene = nominal_scene(scenario.rig)
        stack.robot = franka_from_url(robot, scenario, clock=stack.clock, scene=scene)
        stack._closers.append(stack.robot.close)
        pose_source = MeasuredPoseSource(stack.robot, scene)
        stack.rig = {"nominal": {"bracket_euler_deg": list(scenario.rig.bracket_euler_deg),
                                 "bracket_translation_m": list(scenario.rig.bracket_translation_m),
                                 "sphere_centre_m": list(scenario.rig.sphere_centre_m)},
                     "as_built": "the lab rig (measured, not simulated)"}
        robot_desc = f"Franka via franky at {robot} (live safety shadow)"
    else:
        from raptar_twin.backends.twin import TwinRobot, TwinWorld

        world = TwinWorld(scenario, day_seed=day)
        stack.robot = TwinRobot(world, stack.clock, np.random.default_rng([seed, 1]),
                                q_init_rad=q_init)
        stack.model = world.scene.model
        stack.rig = world.describe()
        pose_source = stack.robot
        robot_desc = "twin (MuJoCo physics, as-built rig)"
    stack.probe_position = lambda: pose_source.true_poses()[0][:3, 3]
    emulator = None
    if analyzer == "twin":
        from raptar_twin.backends.pxa.emulator import VirtualPXA, serve_analyzer

        rf_model = build_rf_model(scenario.rf, base_dir=scenario.base_dir)
        emulator = VirtualPXA(rf_model, pose_source, stack.clock, np.random.default_rng([seed, 2]))
        server = serve_analyzer(emulator)
        stack._closers.append(server.close)
        resource = server.resource_string
    else:
        resource = analyzer
    stack.analyzer = PxaAnalyzer(resource, timeout_s=scenario.acquisition.timeout_s)
    stack._closers.append(stack.analyzer.close)
    stack.observers.append(_TwinSeeding(seed, None if hardware_robot else stack.robot, emulator))
    stack.describe = {"robot": robot_desc,
                      "analyzer": "virtual PXA over TCP" if emulator else resource,
                      "analyzer_resource": resource, "clock": type(stack.clock).__name__}
    return stack


def _scenario_dir(scenario):
    from pathlib import Path

    return Path(scenario.source).parent


def cmd_plan(args: argparse.Namespace) -> int:
    from raptar_twin.motion.dry_plan import plan_scenario
    from raptar_twin.scenario.spec import load_scenario

    scenario = load_scenario(args.scenario)
    planner = _checked_planner(args.planner)
    summary = plan_scenario(scenario, planner=planner, progress=None if args.json else _progress)
    if not args.json:
        for key, value in summary.items():
            print(f"{key:>22}: {value}")
    else:
        _emit_json(summary)
    return EXIT_OK


def _checked_planner(name: str | None) -> str | None:
    if name is None:
        return None
    from raptar_twin.motion.planning import PLANNERS, resolve_planner_name

    try:
        return resolve_planner_name(name)
    except ValueError:
        from raptar_twin.errors import unknown_choice

        raise ScenarioError("<command line>", "--planner", unknown_choice("planner", name, PLANNERS))


def _progress(done: int, total: int, started_s: float) -> None:
    elapsed = time.perf_counter() - started_s
    eta = elapsed / done * (total - done) if done else 0.0
    width = 30
    filled = int(width * done / total) if total else width
    sys.stderr.write(f"\r[{'#' * filled}{'.' * (width - filled)}] {done}/{total} "
                     f"eta {eta:5.1f} s")
    if done == total:
        sys.stderr.write("\n")
    sys.stderr.flush()


# --- run -------------------------------------------------------------------------------------

class _Progress:
    """Points done, ETA in wall time and in lab time (stderr; stdout stays for results)."""

    def __init__(self, total: int, done: int, clock, quiet: bool) -> None:
        self.total, self.done, self.clock, self.quiet = total, done, clock, quiet
        self.started = time.perf_counter()
        self.lab_started = clock.now_s()
        self.session_done = 0

    def on_point_start(self, point) -> None:
        pass

    def on_point(self, record, motion) -> None:
        self.done += 1
        self.session_done += 1
        if self.quiet:
            return
        wall = time.perf_counter() - self.started
        lab = self.clock.now_s() - self.lab_started
        left = self.total - self.done
        eta_wall = wall / self.session_done * left
        eta_lab = lab / self.session_done * left
        width = 28
        filled = int(width * self.done / self.total)
        sys.stderr.write(f"\r[{'#' * filled}{'.' * (width - filled)}] {self.done}/{self.total} "
                         f"{record.status:<11} eta {eta_wall:6.1f} s wall, "
                         f"{eta_lab / 60:6.1f} min lab ")
        if self.done == self.total:
            sys.stderr.write("\n")
        sys.stderr.flush()


class _TwinSeeding:
    """Seeds every simulated random draw of a point from (seed, point index), so a resumed run
    draws exactly what the uninterrupted run would have drawn."""

    def __init__(self, seed: int, robot, emulator) -> None:
        self.seed, self.robot, self.emulator = seed, robot, emulator

    def on_point_start(self, point) -> None:
        import numpy as np

        if self.robot is not None:
            self.robot.rng = np.random.default_rng([self.seed, 1, point.index])
        if self.emulator is not None:
            self.emulator.rng = np.random.default_rng([self.seed, 2, point.index])

    def on_point(self, record, motion) -> None:
        pass


def _default_run_dir(scenario_name: str) -> str:
    stamp = time.strftime("%Y%m%dT%H%M%SZ", time.gmtime())
    return f"runs/{scenario_name}-{stamp}"


def run_campaign(scenario, run_dir, *, seed: int = 0, day: int = 0, resume: bool = False,
                 robot: str = "twin", analyzer: str = "twin", rrd: bool = True,
                 view: bool = False, quiet: bool = True, rerun_hint: str = "SCENARIO"):
    """One campaign into ``run_dir`` (new or resumed); returns (summary dict, completeness).

    Library entry point for ``run`` and for tools that run many campaigns (sweeps)."""
    from pathlib import Path

    from raptar_twin.campaign import rundir as campaign
    from raptar_twin.campaign.controller import ScanController
    from raptar_twin.scenario.grid import scan_points
    from raptar_twin.campaign.journal import JOURNAL_NAME, load_meta, read_journal
    from raptar_twin.records import utc_now_iso
    from raptar_twin.motion.planner import MotionPlanner

    points = scan_points(scenario.grid)
    run_dir = Path(run_dir)
    q_init, lab_start_s = None, 0.0
    if resume:
        meta = load_meta(run_dir)
        seed, day = meta.get("seed", seed), meta.get("day", day)
        previous = read_journal(run_dir / JOURNAL_NAME).records
        measured = [r for r in previous if r.q_rad is not None]
        if measured:  # the arm is still where the last measurement left it
            q_init = measured[-1].q_rad
        if previous:
            lab_start_s = max(r.lab_time_s for r in previous)
    stack = _build_backends(scenario, robot, analyzer, seed, day, q_init, lab_start_s)
    try:
        meta = {"scenario": scenario.name, "points": len(points), "seed": seed, "day": day,
                "backends": stack.describe, "rig": stack.rig, "versions": campaign.versions(),
                "started_utc": utc_now_iso()}
        reference = campaign.reference_powers(scenario)
        # The recorder first: a viewer that cannot start must not leave a half-made run dir.
        recorder = None
        if rrd:
            created = not run_dir.exists()
            run_dir.mkdir(parents=True, exist_ok=True)
            try:
                recorder = stack.make_recorder(run_dir / "run.rrd", view, reference)
            except RaptarError:
                if created and not any(run_dir.iterdir()):
                    run_dir.rmdir()
                raise
        opened = campaign.open_run(scenario, run_dir, meta, resume)
        if opened.note:
            print(f"note: {run_dir}: {opened.note}", file=sys.stderr)
        observers = [_Progress(len(points), len(opened.done), stack.clock, quiet),
                     *stack.observers]
        if recorder is not None:
            for record in opened.journal.records:  # a resumed run.rrd starts over: replay
                recorder.on_point(record, None)
            observers.append(recorder)
        controller = ScanController(scenario, points, MotionPlanner(scenario, seed=seed),
                                    stack.robot, stack.analyzer, stack.clock, opened.journal,
                                    observers, probe_position=stack.probe_position)
        try:
            outcome = controller.run(skip=opened.done)
        except (RobotFault, InstrumentError) as exc:
            raise type(exc)(f"{exc}; the journal is intact: resume with raptar-twin run "
                            f"{rerun_hint} --resume {run_dir}") from exc
        finally:
            opened.journal.close()
            if recorder is not None:
                recorder.close()
        result = campaign.finish_run(run_dir, scenario, reference=reference)
    finally:
        stack.close()
    summary = {k: result.get(k) for k in (
        "points", "measured", "coverage", "mae_db", "rmse_db", "std_db", "pearson", "snr_db",
        "max_prx_dbm", "peak_theta_deg", "peak_phi_deg", "min_abs_db", "median_abs_db",
        "max_abs_db", "planning_median_ms", "planning_p95_ms")}
    summary = {"scenario": scenario.name, **summary, "wall_s": outcome.wall_s,
               "estimated_lab_s": outcome.lab_time_s, "run_dir": str(run_dir)}
    return summary, outcome.completeness_summary


def cmd_run(args: argparse.Namespace) -> int:
    from raptar_twin.scenario.spec import load_scenario

    scenario = load_scenario(args.scenario)
    resume = args.resume is not None
    run_dir = args.resume if resume else (args.out or _default_run_dir(scenario.name))
    summary, completeness = run_campaign(
        scenario, run_dir, seed=args.seed, day=args.day, resume=resume, robot=args.robot,
        analyzer=args.analyzer, rrd=not args.no_rrd, view=args.view, quiet=args.json,
        rerun_hint=args.scenario)
    if args.json:
        _emit_json(summary)
    else:
        _print_summary(summary, completeness)
    return EXIT_OK


def _fmt(value) -> str:
    if isinstance(value, float):
        return f"{value:.3f}"
    return "-" if value is None else str(value)


def _print_summary(summary: dict, completeness: str) -> None:
    print(f"run {summary['scenario']}: {completeness}")
    for key, value in summary.items():
        if key != "scenario":
            print(f"  {key:>20}  {_fmt(value)}")


def cmd_bench_planners(args: argparse.Namespace) -> int:
    from raptar_twin.motion.planner_bench import bench_planners
    from raptar_twin.motion.planning import DEFAULT_PLANNER
    from raptar_twin.scenario.spec import load_scenario

    scenarios = [load_scenario(p) for p in args.scenarios]
    names = [_checked_planner(n.strip()) for n in args.planners.split(",") if n.strip()] \
        if args.planners else [DEFAULT_PLANNER, "BITstar", "PRMstar"]
    rows = bench_planners(scenarios, names, timeout_s=args.timeout_s, max_points=args.max_points)
    if args.json:
        _emit_json({"rows": [r.to_json_dict() for r in rows]})
    else:
        print(f"{'planner':<14}{'mean s':>10}{'median s':>10}{'success':>9}{'path rad':>10}")
        for r in rows:
            print(f"{r.planner:<14}{_fmt(r.time_mean_s):>10}{_fmt(r.time_median_s):>10}"
                  f"{r.success_rate:>9.1%}{_fmt(r.path_length_rad_mean):>10}")
    return EXIT_OK


def _scenario_of_run(run_dir):
    from pathlib import Path

    from raptar_twin.campaign.journal import SCENARIO_NAME
    from raptar_twin.scenario.spec import load_scenario

    return load_scenario(Path(run_dir) / SCENARIO_NAME)


def cmd_report(args: argparse.Namespace) -> int:
    from pathlib import Path

    from raptar_twin.campaign import rundir as campaign
    from raptar_twin.analysis.reference_csv import load_reference_csv

    run_dir = Path(args.run_dir)
    scenario = _scenario_of_run(run_dir)
    reference = None
    if args.reference:
        reference = load_reference_csv(args.reference)
    result = campaign.finish_run(run_dir, scenario, reference=reference,
                                 external=reference is not None)
    print(f"{run_dir / 'report.md'}: mae {_fmt(result.get('mae_db'))} dB, "
          f"rho {_fmt(result.get('pearson'))}, coverage {_fmt(result.get('coverage'))}")
    return EXIT_OK


def cmd_compare(args: argparse.Namespace) -> int:
    from pathlib import Path

    from raptar_twin.campaign.journal import JOURNAL_NAME, read_journal
    from raptar_twin.analysis.metrics import repeat_scan_mae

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


def cmd_serve_analyzer(args: argparse.Namespace) -> int:
    from raptar_twin.backends.pxa.emulator import main_serve

    return main_serve(args.host, args.port, seed=args.seed)


def cmd_preflight(args: argparse.Namespace) -> int:
    from raptar_twin.campaign.preflight import run_preflight
    from raptar_twin.scenario.spec import load_scenario

    scenario = load_scenario(args.scenario)
    report = run_preflight(scenario, args.robot, args.analyzer, timeout_s=args.timeout)
    if args.json:
        _emit_json(report.to_json_dict())
    else:
        for line in report.lines():
            print(line)
    failed = report.failed
    if any(c.category in ("robot", "analyzer") for c in failed):
        return EXIT_FAULT
    return EXIT_OTHER if failed else EXIT_OK


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="raptar-twin", description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="command", required=True)

    p = sub.add_parser("validate", help="check a scenario file")
    p.add_argument("scenario")
    p.set_defaults(func=cmd_validate)

    p = sub.add_parser("plan", help="IK + planning for every point, no measurement")
    p.add_argument("scenario")
    p.add_argument("--planner", default=None)
    p.add_argument("--json", action="store_true")
    p.set_defaults(func=cmd_plan)

    p = sub.add_parser("run", help="run a measurement campaign (twin by default)")
    p.add_argument("scenario")
    p.add_argument("--out", default=None, help="run directory (default runs/<scenario>-<UTC>)")
    p.add_argument("--seed", type=int, default=0, help="noise seed (repeat scans: change it)")
    p.add_argument("--day", type=int, default=0,
                   help="twin calibration draw: same day = same as-built rig")
    p.add_argument("--resume", default=None, metavar="RUN_DIR")
    p.add_argument("--robot", default="twin", help="twin | franka://HOST")
    p.add_argument("--analyzer", default="twin", help="twin | VISA resource string")
    p.add_argument("--view", action="store_true", help="open the rerun viewer live")
    p.add_argument("--no-rrd", action="store_true", help="skip the rerun recording")
    p.add_argument("--json", action="store_true")
    p.set_defaults(func=cmd_run)

    p = sub.add_parser("bench-planners", help="Table III analogue over scenarios' targets")
    p.add_argument("scenarios", nargs="+")
    p.add_argument("--planners", default=None, help="comma-separated (default RRTConnect,BITstar,PRMstar)")
    p.add_argument("--timeout-s", type=float, default=2.0)
    p.add_argument("--max-points", type=int, default=None, help="first N points per scenario")
    p.add_argument("--json", action="store_true")
    p.set_defaults(func=cmd_bench_planners)

    p = sub.add_parser("report", help="metrics, plots and report.md of a run directory")
    p.add_argument("run_dir")
    p.add_argument("--reference", default=None, help="CSV phi_deg,theta_deg,radius_m,power_dbm")
    p.set_defaults(func=cmd_report)

    p = sub.add_parser("compare", help="repeat-scan MAE between two runs")
    p.add_argument("run_a")
    p.add_argument("run_b")
    p.add_argument("--json", action="store_true")
    p.set_defaults(func=cmd_compare)

    p = sub.add_parser("serve-analyzer", help="serve a virtual PXA over raw SCPI/TCP")
    p.add_argument("--host", default="127.0.0.1")
    p.add_argument("--port", type=int, default=0)
    p.add_argument("--seed", type=int, default=0)
    p.set_defaults(func=cmd_serve_analyzer)

    p = sub.add_parser("preflight", help="lab-day checks before the first real motion")
    p.add_argument("scenario")
    p.add_argument("--robot", default="twin", help="twin | franka://HOST")
    p.add_argument("--analyzer", default="twin", help="twin | VISA resource string")
    p.add_argument("--timeout", type=float, default=5.0, help="connection timeout (s)")
    p.add_argument("--json", action="store_true")
    p.set_defaults(func=cmd_preflight)

    # --- issue 7 (twin fidelity): reproduce, sweep, selftest --------------------------------
    # Implementations live in fidelity.py, sweep.py and selftest.py; this block only parses.
    def _cmd_reproduce(a: argparse.Namespace) -> int:
        from raptar_twin.studies.fidelity import reproduce_main

        return reproduce_main(out=a.out, scenario_dir=a.scenario_dir, n_intra=a.intra,
                              n_days=a.days, n_manual=a.manual, seed=a.seed, day=a.day,
                              scheduler=a.scheduler, workers=a.workers, as_json=a.json)

    def _cmd_sweep(a: argparse.Namespace) -> int:
        from raptar_twin.studies.sweep import sweep_main

        return sweep_main(a.scenario, samples=a.samples, seed=a.seed, profile=a.profile,
                          impairments=a.impairments, scheduler=a.scheduler, workers=a.workers,
                          out=a.out, as_json=a.json)

    def _cmd_selftest(a: argparse.Namespace) -> int:
        from raptar_twin.studies.selftest import selftest_main

        return selftest_main(a.scenario, out=a.out, seed=a.seed, day=a.day, as_json=a.json)

    p = sub.add_parser("reproduce", help="the paper's Tables V-VII on the twin, both profiles")
    p.add_argument("--out", default=None, help="output directory (default runs/reproduce-<UTC>)")
    p.add_argument("--scenario-dir", default="scenarios", help="where the table4_*.toml live")
    p.add_argument("--intra", type=int, default=3, help="intra-day scans per configuration")
    p.add_argument("--days", type=int, default=3, help="days per configuration (incl. the first)")
    p.add_argument("--manual", type=int, default=2, help="manual-profile scans per configuration")
    p.add_argument("--seed", type=int, default=0, help="first noise seed")
    p.add_argument("--day", type=int, default=0, help="first day seed")
    p.add_argument("--scheduler", default=None, metavar="ADDRESS", help="Dask scheduler address")
    p.add_argument("--workers", type=int, default=None, help="LocalCluster workers (default 2)")
    p.add_argument("--json", action="store_true")
    p.set_defaults(func=_cmd_reproduce)

    p = sub.add_parser("sweep", help="Monte-Carlo uncertainty budget on Dask")
    p.add_argument("scenario")
    p.add_argument("--samples", type=int, required=True, help="campaigns per configuration")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--profile", default="semi_anechoic_lab",
                   help="semi_anechoic_lab | manual_probe_station")
    p.add_argument("--impairments", default=None,
                   help="comma-separated impairment groups (default: all of the profile)")
    p.add_argument("--scheduler", default=None, metavar="ADDRESS", help="Dask scheduler address")
    p.add_argument("--workers", type=int, default=None, help="LocalCluster workers (default 2)")
    p.add_argument("--out", default=None, help="output directory (default runs/sweep-...)")
    p.add_argument("--json", action="store_true")
    p.set_defaults(func=_cmd_sweep)

    p = sub.add_parser("selftest", help="corner-reflector self-test: is the peak where expected?")
    p.add_argument("scenario", nargs="?", default="scenarios/selftest_corner_reflector.toml")
    p.add_argument("--out", default=None, help="run directory")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--day", type=int, default=0)
    p.add_argument("--json", action="store_true")
    p.set_defaults(func=_cmd_selftest)
    # --- end of the issue 7 block ---------------------------------------------------------------
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    func: Callable[[argparse.Namespace], int] = args.func
    try:
        return func(args)
    except ScenarioError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except (RobotFault, InstrumentError) as exc:
        print(f"error: {type(exc).__name__}: {exc}", file=sys.stderr)
        return EXIT_FAULT
    except RaptarError as exc:
        print(f"error: {type(exc).__name__}: {exc}", file=sys.stderr)
        return EXIT_OTHER
    except KeyboardInterrupt:
        print("error: interrupted", file=sys.stderr)
        return EXIT_OTHER


if __name__ == "__main__":
    sys.exit(main())
