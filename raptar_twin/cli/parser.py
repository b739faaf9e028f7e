"""The ``raptar-twin`` argument parser: every command, its flags and its help text."""

from __future__ import annotations

import argparse
from collections.abc import Callable

from raptar_twin.cli.campaign_commands import (
    cmd_compare,
    cmd_export,
    cmd_plan,
    cmd_preflight,
    cmd_report,
    cmd_run,
    cmd_station,
    cmd_status,
    cmd_validate,
)
from raptar_twin.cli.log_setup import LOG_LEVELS
from raptar_twin.cli.study_commands import (
    cmd_calibrate,
    cmd_check,
    cmd_dwell_study,
    cmd_replay,
    cmd_reproduce,
    cmd_selftest,
    cmd_sweep,
)
from raptar_twin.cli.tool_commands import cmd_bench_planners, cmd_serve_analyzer

DESCRIPTION = ("``raptar-twin`` command line: parses arguments, calls the library, prints, maps "
               "exit codes.")
SELFTEST_SCENARIO = "selftest_corner_reflector"


class _VersionAction(argparse.Action):
    """``--version``: the version and the git commit it runs from, worked out only when asked
    (reading the checkout costs nothing the other commands should pay)."""

    def __init__(self, option_strings, dest=argparse.SUPPRESS, default=argparse.SUPPRESS,
                 help="the version and the git commit (or 'installed package')") -> None:
        super().__init__(option_strings, dest=dest, default=default, nargs=0, help=help)

    def __call__(self, parser, namespace, values, option_string=None) -> None:
        from raptar_twin.campaign.provenance import project_source

        source = project_source()
        if source.get("git_commit"):
            where = f"git commit {source['git_commit']}" + (
                ", with uncommitted changes" if source.get("dirty") else "")
        else:
            where = source.get("source", "installed package")
        print(f"raptar-twin {source['version']} ({where})")  # stdout, as argparse's own
        parser.exit()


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


def _add_dask(p: argparse.ArgumentParser) -> None:
    p.add_argument("--scheduler", default=None, metavar="ADDRESS", help="Dask scheduler address")
    p.add_argument("--workers", type=int, default=None, help="LocalCluster workers (default 2)")


def _campaign_commands(sub) -> None:
    _scan_commands(sub)
    _run_dir_commands(sub)
    _lab_commands(sub)


def _scan_commands(sub) -> None:
    """A scenario checked, planned or run."""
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


def _run_dir_commands(sub) -> None:
    """What a run directory (or the station) is asked."""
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


def _lab_commands(sub) -> None:
    """The twin against measured runs, and the lab day's checks."""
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
    _budget_commands(sub)
    _check_commands(sub)


def _budget_commands(sub) -> None:
    """Studies over many campaigns on Dask: the paper's tables, uncertainty, dwell."""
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


def _check_commands(sub) -> None:
    """Regression bands and the self-test."""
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
    parser = argparse.ArgumentParser(prog="raptar-twin", description=DESCRIPTION)
    parser.add_argument("--version", action=_VersionAction)
    _logging_options(parser)
    sub = parser.add_subparsers(dest="command", required=True)
    _campaign_commands(sub)
    _tool_commands(sub)
    _study_commands(sub)
    return parser
