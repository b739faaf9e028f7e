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
    from raptar_twin.grid import scan_points
    from raptar_twin.scenario import load_scenario

    scenario = load_scenario(args.scenario)
    points = scan_points(scenario.grid)
    print(f"{args.scenario}: ok: scenario {scenario.name!r}, {len(points)} points, "
          f"{len(scenario.grid.shells)} shell(s), riser {'on' if scenario.rig.riser else 'off'}")
    return EXIT_OK


def cmd_plan(args: argparse.Namespace) -> int:
    from raptar_twin.plan_summary import plan_scenario
    from raptar_twin.scenario import load_scenario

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
    from raptar_twin.planning import PLANNERS, resolve_planner_name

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
