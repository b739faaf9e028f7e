"""Command-line inputs the library does not check itself: planner names, the station, the
default output directory of a study. A refusal names the flag (``error: <command line>: --flag:
problem``).
"""

from __future__ import annotations

import argparse
from pathlib import Path

from raptar_twin.errors import ScenarioError

CLI = "<command line>"


def study_out_dir(given: str | None, prefix: str) -> Path:
    from raptar_twin.campaign.run import default_run_dir

    return Path(given) if given else default_run_dir(prefix)


def checked_planner(name: str | None) -> str | None:
    from raptar_twin.scenario.motion_spec import resolve_planner_name

    if name is None:
        return None
    try:
        return resolve_planner_name(name)
    except ValueError as exc:
        raise ScenarioError(CLI, "--planner", str(exc)) from None


def station_of(args: argparse.Namespace):
    from raptar_twin.campaign.station import resolve_station

    return resolve_station(args.station, {k: getattr(args, k, None)
                                          for k in ("robot", "analyzer")})
