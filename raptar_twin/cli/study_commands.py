"""The ``raptar-twin`` commands that run studies over campaigns or their run directories:
replay, calibrate, reproduce, sweep, dwell-study, selftest, check.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Callable, Sequence
from dataclasses import asdict
from pathlib import Path

from raptar_twin.cli.inputs import CLI, study_out_dir
from raptar_twin.cli.output import emit_json, progress_callback
from raptar_twin.errors import ScenarioError
from raptar_twin.exit_codes import EXIT_BANDS, EXIT_OK, EXIT_OTHER
from raptar_twin.run_layout import RunLayout


def cmd_replay(args: argparse.Namespace) -> int:
    from raptar_twin.studies.replay import replay_run

    if not args.flag_sigma > 0:
        raise ScenarioError(CLI, "--flag-sigma", f"must be > 0, got {args.flag_sigma!r}")
    result = replay_run(args.run_dir, profile=args.profile, flag_sigma=args.flag_sigma)
    summary = result.summary()
    if args.json:
        emit_json(summary)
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
        print(f"{RunLayout(args.run_dir).replay_csv}")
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
        emit_json(result.to_json_dict())
    else:
        print(estimates_markdown(result))
        print(f"{result.points} points: residual RMS {result.rms_before_db:.3f} -> "
              f"{result.rms_after_db:.3f} dB, MAE {result.mae_before_db:.3f} -> "
              f"{result.mae_after_db:.3f} dB, chi2/dof {result.chi2_per_dof:.2f}")
        print(result.profile_path)
    return EXIT_OK


def cmd_reproduce(args: argparse.Namespace) -> int:
    from raptar_twin.studies.reproduce import ReproduceOptions, run_reproduce
    from raptar_twin.studies.reproduce_report import (
        held_out_markdown,
        tables_markdown,
        targets_markdown,
    )

    out_dir = study_out_dir(args.out, "reproduce")
    progress, bar = progress_callback("reproduce", args.json)
    with bar:
        result = run_reproduce(out_dir, ReproduceOptions(
            scenario_dir=args.scenario_dir, n_intra=args.intra, n_days=args.days,
            n_manual=args.manual, n_draws=args.draws, seed=args.seed, day=args.day,
            scheduler=args.scheduler, workers=args.workers, profiles=args.profiles),
            progress=progress)
    if args.json:
        held = result.held_out
        emit_json({"out_dir": str(out_dir), "targets": [asdict(t) for t in result.targets],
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
    from raptar_twin.scenario.loader import load_scenario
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
    out_dir = study_out_dir(args.out, f"sweep-{scenario.name}")
    progress, bar = progress_callback("sweep", args.json)
    with bar:
        result = run_sweep(scenario, SweepOptions(
            samples=args.samples, seed=args.seed, profile=PROFILES[profile],
            groups=None if groups is None else tuple(groups), extra=extra,
            scheduler=args.scheduler, workers=args.workers), out_dir=out_dir, progress=progress)
    _print_study(args, {"scenario": result.scenario, "profile": result.profile,
                        "samples": result.samples, "seed": result.seed,
                        "rows": [asdict(r) for r in result.rows], "out_dir": str(out_dir)},
                 lambda: budget_table_markdown(result.rows),
                 (out_dir / "sweep.md", out_dir / "sweep.png"))
    return EXIT_OK


def cmd_dwell_study(args: argparse.Namespace) -> int:
    from raptar_twin.scenario.loader import load_scenario
    from raptar_twin.studies.dwell import DwellStudyOptions, dwell_table_markdown, run_dwell_study

    scenario = load_scenario(args.scenario)
    lists = {}
    for flag, text in (("--dwells", args.dwells), ("--adaptive-min-s", args.adaptive_min_s)):
        try:
            lists[flag] = [float(d) for d in text.split(",") if d.strip()] if text else []
        except ValueError:
            raise ScenarioError(CLI, flag, f"must be comma-separated seconds, got "
                                f"{text!r}") from None
    out_dir = study_out_dir(args.out, f"dwell-study-{scenario.name}")
    progress, bar = progress_callback("dwell-study", args.json)
    with bar:
        result = run_dwell_study(scenario, DwellStudyOptions(
            dwells_s=tuple(lists["--dwells"]), adaptive=not args.no_adaptive,
            adaptive_min_s=tuple(lists["--adaptive-min-s"]), seeds=args.seeds, seed=args.seed,
            day=args.day, scheduler=args.scheduler, workers=args.workers), out_dir=out_dir,
            progress=progress)
    _print_study(args, {"scenario": result.scenario, "seeds": result.seeds, "seed": result.seed,
                        "day": result.day, "rows": [asdict(r) for r in result.rows],
                        "out_dir": str(out_dir)},
                 lambda: dwell_table_markdown(result.rows),
                 (out_dir / "dwell_study.md", out_dir / "dwell_study.png"))
    return EXIT_OK


def _print_study(args: argparse.Namespace, summary: dict, table: Callable[[], str],
                 files: Sequence[Path]) -> None:
    """A study's ``--json`` object, or its markdown table and the files it wrote."""
    if args.json:
        emit_json(summary)
    else:
        print(table())
        print("\n" + ", ".join(map(str, files)))


def cmd_selftest(args: argparse.Namespace) -> int:
    """Exit 0 when the peak is where expected, 1 when not."""
    from raptar_twin.scenario.loader import load_scenario
    from raptar_twin.studies.selftest import run_selftest

    scenario = load_scenario(args.scenario)
    result, run_dir = run_selftest(scenario, out=args.out, seed=args.seed, day=args.day)
    if args.json:
        emit_json(asdict(result) | {"run_dir": str(run_dir)})
    else:
        print(f"selftest {scenario.name}: {result.message}")
        print(f"selftest {scenario.name}: {result.bracket_message}")
    return EXIT_OK if result.ok else EXIT_OTHER


def cmd_check(args: argparse.Namespace) -> int:
    """Exit 0 when every band holds, 4 when any is violated."""
    from raptar_twin.scenario.loader import load_scenario
    from raptar_twin.studies import check

    scenarios = [load_scenario(s) for s in args.scenarios]
    out_dir = study_out_dir(args.out, "check")
    if args.suggest:
        for scenario in scenarios:
            bands = check.suggest(scenario, out_dir, seeds=args.seeds, day=args.day,
                                  workers=args.workers)
            print(f"# {scenario.name}: [expect] bands from noise seeds 0-{args.seeds - 1}")
            print(check.bands_toml(bands), end="")
        return EXIT_OK
    if args.accept and not args.baseline:
        raise ScenarioError(CLI, "--accept", "needs --baseline DIR (where to store the runs)")
    problem = check.baseline_index_problem(args.baseline) if args.accept else None
    if problem:
        print(f"note: {problem}; --accept replaces it", file=sys.stderr)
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
