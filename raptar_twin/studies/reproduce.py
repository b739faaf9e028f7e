"""``reproduce``: the paper's four Table IV configurations on the twin, against Tables V-VII.

The configurations run with the ``semi_anechoic_lab`` profile (the repeatability protocol of
:mod:`raptar_twin.studies.fidelity`, over ``n_draws`` as-built bracket draws) and with the
``manual_probe_station`` profile (``n_manual`` scans); the result is written as Tables V, VI and
VII side by side with the paper's numbers and the differences, plus the fidelity targets with a
verdict -- and, where a target is missed, the physical reason -- to ``reproduce.md`` /
``reproduce.json`` in the output directory (:mod:`raptar_twin.studies.reproduce_report`). All
run directories are kept under ``runs/`` (each a complete, reproducible ``raptar-twin run``
directory), and the whole protocol runs as one Dask batch.

**Calibrated cells.** A calibrated profile (``calibrate``) is tied to one rig, and the four
configurations stand on two (the riser and the table): ``profiles`` gives at most one per rig,
and the configurations on a profile's rig run in its calibrated cell.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from raptar_twin.errors import ScenarioError
from raptar_twin.scenario.impairments import MANUAL_PROBE_STATION, SEMI_ANECHOIC_LAB, apply_profile
from raptar_twin.scenario.spec import Scenario
from raptar_twin.studies.dask_runner import run_tasks
from raptar_twin.studies.fidelity import (
    DEFAULT_DRAWS,
    TABLE_IV,
    ConfigResult,
    TrialPlan,
    evaluate_targets,
    held_out_from_runs,
    over_draws,
    plan_tasks,
    protocol_plans,
    summarize,
)
from raptar_twin.studies.reproduce_report import write_reproduce_report
from raptar_twin.studies.reproduce_result import ReproduceResult


@dataclass(frozen=True)
class ReproduceOptions:
    """What ``reproduce`` runs, and where.

    ``scenario_dir``: where the Table IV scenarios are read (default: the shipped ones);
    ``n_draws``: as-built bracket draws of the automated protocol (the manual station has no
    bracket: its scans are run once); ``profiles``: calibrated profile files (``calibrate``), at
    most one per rig: the automated protocol of every configuration on a profile's rig runs in
    that calibrated cell (a calibrated bracket is not redrawn: its draws differ only in their
    noise seeds and days), the others on the nominal rig."""

    scenario_dir: str | Path | None = None
    scenarios: Sequence[str] = TABLE_IV
    n_intra: int = 3
    n_days: int = 3
    n_manual: int = 2
    n_draws: int = DEFAULT_DRAWS
    seed: int = 0
    day: int = 0
    scheduler: str | None = None  # a running Dask scheduler; None: a LocalCluster
    workers: int | None = None
    extra: dict | None = None  # scenario fields layered on both profiles
    profiles: Sequence[str | Path] = ()


def _with_bracket_draw(extra: dict | None, draw: int) -> dict:
    merged = {table: dict(values) for table, values in (extra or {}).items()}
    merged.setdefault("placement", {})["bracket_seed"] = draw
    return merged


def _overlaid(extra: dict, overlay: dict) -> dict:
    """``extra`` with a calibrated profile's fields on top, table by table."""
    merged = {table: dict(values) for table, values in extra.items()}
    for table, values in overlay.items():
        merged.setdefault(table, {}).update(values)
    return merged


def match_profiles(profiles: Sequence[Any], rigs: dict[str, str]) -> dict[str, Any]:
    """Configuration -> the calibrated profile of its rig (``rigs``: configuration -> rig
    fingerprint). Every profile must belong to one of the rigs, and each rig has at most one:
    a profile is tied to the rig it was fitted on, and reproduce mixes rigs."""
    by_rig: dict[str, Any] = {}
    for prof in profiles:
        if prof.rig_fingerprint in by_rig:
            raise ScenarioError(prof.path, "profile.rig_fingerprint",
                                f"the same rig ({prof.rig_fingerprint}) as "
                                f"{by_rig[prof.rig_fingerprint].path}; give one profile per rig")
        if prof.rig_fingerprint not in rigs.values():
            known = ", ".join(f"{n} {fp}" for n, fp in rigs.items())
            raise ScenarioError(prof.path, "profile.rig_fingerprint",
                                f"calibrated on a rig ({prof.rig_fingerprint}) that no "
                                f"configuration uses ({known})")
        by_rig[prof.rig_fingerprint] = prof
    return {n: by_rig[fp] for n, fp in rigs.items() if fp in by_rig}



def _check_counts(o: ReproduceOptions) -> None:
    for key, value, low in (("intra", o.n_intra, 1), ("days", o.n_days, 1),
                            ("manual", o.n_manual, 1), ("draws", o.n_draws, 1)):
        if value < low:
            raise ScenarioError("<reproduce>", key, f"must be >= {low}, got {value}")


def _plan(o: ReproduceOptions, out_dir: Path) -> tuple[
        list[TrialPlan], dict[tuple[str, str, int | None], Scenario], dict[str, Any]]:
    """Every trial of both profiles, the profiled scenario of each (profile, configuration,
    draw), and the calibrated profile of each configuration that has one."""
    from raptar_twin.scenario.as_built import (
        load_profile_file,
        profile_overlay,
        rig_fingerprint,
    )
    from raptar_twin.scenario.loader import load_scenario

    lab, hand = SEMI_ANECHOIC_LAB.name, MANUAL_PROBE_STATION.name
    bases = {name: load_scenario(name if o.scenario_dir is None
                                 else Path(o.scenario_dir) / f"{name}.toml")
             for name in o.scenarios}
    calibrated = match_profiles([load_profile_file(p) for p in o.profiles],
                                {n: rig_fingerprint(b) for n, b in bases.items()})
    profiled: dict[tuple[str, str, int | None], Scenario] = {}
    plans: list[TrialPlan] = []
    for name, base in bases.items():
        overlay = profile_overlay(calibrated[name], base) if name in calibrated else {}
        for k in range(o.n_draws):
            profiled[(lab, name, k)] = apply_profile(
                base, SEMI_ANECHOIC_LAB, extra=_overlaid(_with_bracket_draw(o.extra, k), overlay))
            plans += protocol_plans(name, lab, out_dir, o.n_intra, o.n_days, o.seed, o.day,
                                    draw=k)
        profiled[(hand, name, None)] = apply_profile(base, MANUAL_PROBE_STATION, extra=o.extra)
        plans += protocol_plans(name, hand, out_dir, o.n_manual, 1, o.seed, o.day)
    return plans, profiled, calibrated


def run_reproduce(out_dir: str | Path, options: ReproduceOptions = ReproduceOptions(), *,
                  progress: Callable[[int, int], None] | None = None) -> ReproduceResult:
    """Run everything (one Dask batch), summarize, evaluate targets, write the report.

    Everything is checked before anything is run or written."""
    o = options
    _check_counts(o)
    lab, hand = SEMI_ANECHOIC_LAB.name, MANUAL_PROBE_STATION.name
    plans, profiled, calibrated = _plan(o, Path(out_dir))
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    results = run_tasks(plan_tasks(plans, profiled), scheduler=o.scheduler, workers=o.workers,
                        progress=progress)

    def summary(name: str, prof: str, draw: int | None) -> ConfigResult:
        idx = [i for i, p in enumerate(plans)
               if p.profile == prof and p.scenario == name and p.draw == draw]
        return summarize(name, prof, [plans[i] for i in idx], [results[i] for i in idx])

    automated = {n: over_draws([summary(n, lab, k) for k in range(o.n_draws)])
                 for n in o.scenarios}
    manual = {n: summary(n, hand, None) for n in o.scenarios}
    targets = tuple(evaluate_targets(automated, manual))
    settings = {"n_intra": o.n_intra, "n_days": o.n_days, "n_manual": o.n_manual,
                "n_draws": o.n_draws, "seed": o.seed, "day": o.day,
                "scenarios": list(o.scenarios), "extra": o.extra or {},
                "profiles": {n: calibrated[n].path for n in o.scenarios if n in calibrated}}
    result = ReproduceResult(automated, manual, targets, settings, held_out_from_runs(automated))
    write_reproduce_report(result, out)
    return result
