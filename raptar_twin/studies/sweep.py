"""Monte-Carlo uncertainty budget on Dask (the runner: :mod:`raptar_twin.studies.dask_runner`).

``sweep SCENARIO --samples N``: for a profile (default ``semi_anechoic_lab``) run N twin campaigns
with *no* impairment (the ideal twin: what remains is physics the reference shares, plus the
arm's settling), with *each impairment group alone*, and with *all together*; report each
group's MAE, RMSE and rho (mean and spread over the samples) and its contribution (mean MAE /
RMSE above the ideal, rho below it), as a table (``sweep.md``, ``sweep.json``) and a plot
(``sweep.png``).

Each sample is a different as-built lab: its noise seed and day seed come from
``SeedSequence((seed, crc32(config), sample))`` and, unlike in ``reproduce``, the bracket error is
redrawn per sample (``placement.bracket_error_per_day``), so the bracket's tolerance enters the
budget as a distribution and not as one lab's draw. A task depends only on its seeds, results are
gathered and ordered by (config, sample), so the table is identical whatever the number of
workers.
"""

from __future__ import annotations

import math
import zlib
from collections.abc import Callable, Iterable, Sequence
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np

from raptar_twin.errors import ScenarioError
from raptar_twin.files import write_json_atomic, write_text_atomic
from raptar_twin.scenario.impairments import SEMI_ANECHOIC_LAB, Profile, apply_profile
from raptar_twin.scenario.spec import Scenario
from raptar_twin.studies.dask_runner import CampaignTask, run_tasks
from raptar_twin.studies.figure_files import save_figure
from raptar_twin.studies.number_format import count_with_faults, fixed, mean_plus_minus_sd

IDEAL = "none"
ALL = "all"
METRICS = ("mae_db", "rmse_db", "pearson")


# --- the Monte-Carlo budget ------------------------------------------------------------------------

def sample_seeds(seed: int, config: str, sample: int) -> tuple[int, int]:
    """(noise seed, day seed) of one sample: a pure function of (seed, config, sample)."""
    ss = np.random.SeedSequence([int(seed), zlib.crc32(config.encode()), int(sample)])
    noise, day = ss.generate_state(2)
    return int(noise), int(day)


def sweep_configs(profile: Profile, groups: Iterable[str] | None = None) -> list[tuple[str, tuple[str, ...]]]:
    """(label, enabled groups): the ideal twin, each group alone, all groups together."""
    chosen = tuple(profile.groups if groups is None else groups)
    unknown = [g for g in chosen if g not in profile.groups]
    if unknown:
        from raptar_twin.errors import unknown_choice

        raise ScenarioError("<sweep>", "impairments",
                            unknown_choice("impairment", unknown[0], profile.groups))
    return [(IDEAL, ()), *((g, (g,)) for g in chosen), (ALL, chosen)]


def sweep_tasks(scenario: Scenario, profile: Profile, samples: int, seed: int = 0,
                groups: Iterable[str] | None = None,
                extra: dict | None = None) -> list[CampaignTask]:
    if samples < 1:
        raise ScenarioError("<sweep>", "samples", f"must be >= 1, got {samples}")
    # Every sample is its own as-built lab: the bracket is redrawn with the sample's day seed.
    placement = {"bracket_error_per_day": True, **(extra or {}).get("placement", {})}
    layer = {**(extra or {}), "placement": placement}
    tasks = []
    for c, (label, enabled) in enumerate(sweep_configs(profile, groups)):
        s = apply_profile(scenario, profile, enabled, layer)
        for i in range(samples):
            noise, day = sample_seeds(seed, label, i)
            tasks.append(CampaignTask((c, label, i), s.text, s.source, noise, day))
    return tasks


@dataclass(frozen=True)
class BudgetRow:
    impairment: str
    samples: int  # campaigns that finished (faulted ones are counted in ``failed``)
    mae_db_mean: float | None
    mae_db_std: float | None
    rmse_db_mean: float | None
    rmse_db_std: float | None
    pearson_mean: float | None
    pearson_std: float | None
    delta_mae_db: float | None  # mean MAE above the ideal twin
    delta_rmse_db: float | None
    delta_pearson: float | None  # ideal rho minus this rho (>= 0: the impairment costs correlation)
    failed: int = 0


def _stat(values: list[float | None]) -> tuple[float | None, float | None]:
    v = [x for x in values if x is not None and math.isfinite(x)]
    if not v:
        return None, None
    return float(np.mean(v)), float(np.std(v))


def budget_rows(results: Sequence[dict[str, Any]]) -> list[BudgetRow]:
    """Aggregate per configuration, in config order (results carry ``key`` = (c, label, i))."""
    by: dict[int, tuple[str, list[dict]]] = {}
    for r in sorted(results, key=lambda r: (r["key"][0], r["key"][2])):
        by.setdefault(r["key"][0], (r["key"][1], []))[1].append(r)
    ok = {c: (label, [r for r in rs if not r.get("error")]) for c, (label, rs) in by.items()}
    stats = {c: {m: _stat([r[m] for r in rs]) for m in METRICS} for c, (_, rs) in ok.items()}
    ideal = next((stats[c] for c, (label, _) in by.items() if label == IDEAL), None)
    rows = []
    for c in sorted(by):
        label, rs = by[c]
        s = stats[c]

        def delta(metric: str, sign: float = 1.0) -> float | None:
            if ideal is None or s[metric][0] is None or ideal[metric][0] is None:
                return None
            return sign * (s[metric][0] - ideal[metric][0])

        finished = len(ok[c][1])
        rows.append(BudgetRow(label, finished, *s["mae_db"], *s["rmse_db"], *s["pearson"],
                              delta("mae_db"), delta("rmse_db"), delta("pearson", -1.0),
                              len(rs) - finished))
    return rows


def budget_table_markdown(rows: Sequence[BudgetRow]) -> str:
    lines = ["| impairment | samples | MAE dB (mean +- sd) | RMSE dB | rho | dMAE dB | dRMSE dB | "
             "d(1-rho) |", "|---|---:|---:|---:|---:|---:|---:|---:|"]
    for r in rows:
        lines.append(f"| {r.impairment} | {count_with_faults(r.samples, r.failed)} | "
                     f"{mean_plus_minus_sd(r.mae_db_mean, r.mae_db_std, 3)} | "
                     f"{mean_plus_minus_sd(r.rmse_db_mean, r.rmse_db_std, 3)} | "
                     f"{mean_plus_minus_sd(r.pearson_mean, r.pearson_std, 4)} | "
                     f"{fixed(r.delta_mae_db, 3)} | "
                     f"{fixed(r.delta_rmse_db, 3)} | {fixed(r.delta_pearson, 4)} |")
    return "\n".join(lines)


def write_budget_plot(rows: Sequence[BudgetRow], path: Path, title: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    shown = [r for r in rows if r.impairment != IDEAL]
    labels = [r.impairment for r in shown]
    x = np.arange(len(shown))
    fig, axes = plt.subplots(1, 3, figsize=(13, 4.2), sharex=True)
    for ax, (attr, std_attr, name) in zip(axes, (("mae_db_mean", "mae_db_std", "MAE (dB)"),
                                                 ("rmse_db_mean", "rmse_db_std", "RMSE (dB)"),
                                                 ("pearson_mean", "pearson_std", "Pearson rho"))):
        vals = [getattr(r, attr) if getattr(r, attr) is not None else np.nan for r in shown]
        errs = [getattr(r, std_attr) or 0.0 for r in shown]
        colors = ["tab:red" if r.impairment == ALL else "tab:blue" for r in shown]
        ax.bar(x, vals, yerr=errs, color=colors, capsize=3)
        ideal = next((getattr(r, attr) for r in rows if r.impairment == IDEAL), None)
        if ideal is not None:
            ax.axhline(ideal, color="k", lw=1, ls="--", label="no impairment")
            ax.legend(fontsize=8)
        ax.set_title(name)
        ax.set_xticks(x, labels, rotation=60, ha="right", fontsize=8)
        if attr == "pearson_mean":
            lo = min([v for v in vals if math.isfinite(v)] + [ideal or 1.0])
            ax.set_ylim(max(0.0, lo - 0.01), 1.0005)
    fig.suptitle(title)
    fig.tight_layout()
    save_figure(fig, path)


@dataclass(frozen=True)
class SweepResult:
    scenario: str
    profile: str
    samples: int
    seed: int
    rows: tuple[BudgetRow, ...]
    results: tuple[dict[str, Any], ...]
    out_dir: Path | None

    def to_json_dict(self) -> dict[str, Any]:
        return {"scenario": self.scenario, "profile": self.profile, "samples": self.samples,
                "seed": self.seed, "rows": [asdict(r) for r in self.rows],
                "runs": [{k: v for k, v in r.items() if k != "run_dir"} for r in self.results]}


@dataclass(frozen=True)
class SweepOptions:
    """What a sweep runs: ``samples`` campaigns per configuration of ``profile`` (``groups``: the
    impairment groups studied alone, default all), and on which Dask cluster."""

    samples: int
    seed: int = 0
    profile: Profile = SEMI_ANECHOIC_LAB
    groups: tuple[str, ...] | None = None
    extra: dict | None = None  # scenario fields layered on the profile (a calibrated rig)
    scheduler: str | None = None  # a running Dask scheduler; None: a LocalCluster
    workers: int | None = None


def run_sweep(scenario: Scenario, options: SweepOptions, *, out_dir: str | Path | None = None,
              progress: Callable[[int, int], None] | None = None) -> SweepResult:
    """The Monte-Carlo budget (module docstring); writes sweep.{json,md,png} if ``out_dir``."""
    o = options
    tasks = sweep_tasks(scenario, o.profile, o.samples, o.seed, o.groups, o.extra)
    results = run_tasks(tasks, scheduler=o.scheduler, workers=o.workers, progress=progress)
    rows = tuple(budget_rows(results))
    result = SweepResult(scenario.name, o.profile.name, o.samples, o.seed, rows, tuple(results),
                         None if out_dir is None else Path(out_dir))
    if out_dir is not None:
        write_sweep_outputs(result, Path(out_dir))
    return result


def write_sweep_outputs(result: SweepResult, out: Path) -> None:
    out.mkdir(parents=True, exist_ok=True)
    write_json_atomic(out / "sweep.json", result.to_json_dict())
    title = f"{result.scenario}: {result.profile}, {result.samples} samples/config, seed {result.seed}"
    write_budget_plot(result.rows, out / "sweep.png", title)
    faults = [r for r in result.results if r.get("error")]
    fault_text = "".join(f"- {r['key'][1]} sample {r['key'][2]} (seed {r['seed']}, day {r['day']}): "
                         f"{r['error']}\n" for r in faults)
    text = (f"# Uncertainty budget: {title}\n\n"
            "Each impairment alone and all together, on the twin (MAE/RMSE/rho against the "
            "idealized free-space reference); d* = difference to the impairment-free twin.\n\n"
            f"{budget_table_markdown(result.rows)}\n\n![budget](sweep.png)\n"
            + (f"\n## Faulted campaigns (left out of the statistics)\n\n{fault_text}" if faults else ""))
    write_text_atomic(out / "sweep.md", text)
