"""Dwell study: what a shorter or a convergence-based dwell costs in accuracy and saves in lab time.

``dwell-study SCENARIO``: the scenario on the twin with each fixed dwell (default 1, 2, 5, 10,
20 s) and with the adaptive rule (``[acquisition] dwell = "adaptive"``, the scenario's own
adaptive fields when it has them), ``seeds`` noise seeds each (the same seeds for every setting,
so the settings differ by their dwell and not by their draws), all on one as-built day. Per
setting: the lab time, the dwell actually used per point, the MAE against the twin's free-space
reference, and the repeat-scan MAE between the runs of consecutive seeds (a repeat scan is the
same day with a new seed); as a table (``dwell_study.md``, ``dwell_study.json``) and a plot of
both accuracies against lab time (``dwell_study.png``).

The campaigns run on Dask through :func:`raptar_twin.studies.dask_runner.run_tasks`; results are
ordered by (setting, seed), so the table does not depend on the number of workers.
"""

from __future__ import annotations

import math
import shutil
import tempfile
import tomllib
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np

from raptar_twin.analysis.metrics import repeat_scan_mae
from raptar_twin.campaign.journal import read_journal
from raptar_twin.errors import ScenarioError
from raptar_twin.files import write_json_atomic, write_text_atomic
from raptar_twin.records import PointRecord
from raptar_twin.run_layout import RunLayout
from raptar_twin.scenario.impairments import dump_toml
from raptar_twin.scenario.acquisition_spec import ADAPTIVE_DWELL_FIELDS, AcquisitionSpec
from raptar_twin.scenario.spec import Scenario, parse_scenario
from raptar_twin.studies.dask_runner import CampaignTask, run_tasks
from raptar_twin.studies.figure_files import save_figure
from raptar_twin.studies.number_format import count_with_faults, fixed, mean_plus_minus_sd

DEFAULT_DWELLS_S = (1.0, 2.0, 5.0, 10.0, 20.0)
DEFAULT_SEEDS = 3
ADAPTIVE = "adaptive"
MAX_SEEDS = 100


def setting_label(dwell_s: float | None, adaptive_min_s: float | None = None) -> str:
    """``fixed 20 s`` for a fixed dwell; ``adaptive`` for None (``adaptive, min 3 s`` with its
    ``dwell_min_s`` overridden)."""
    if dwell_s is not None:
        return f"fixed {dwell_s:g} s"
    return ADAPTIVE if adaptive_min_s is None else f"{ADAPTIVE}, min {adaptive_min_s:g} s"


def dwell_variant(scenario: Scenario, dwell_s: float | None,
                  adaptive_min_s: float | None = None) -> Scenario:
    """The scenario with a fixed ``dwell_s`` or (None) the adaptive dwell, optionally with its
    ``dwell_min_s`` overridden; everything else as is."""
    data = tomllib.loads(scenario.text)
    acq = dict(data.get("acquisition", {}))
    if dwell_s is None:
        acq.pop("dwell_s", None)
        acq["dwell"] = "adaptive"
        if adaptive_min_s is not None:
            acq["dwell_min_s"] = float(adaptive_min_s)
            acq["dwell_max_s"] = max(float(acq.get("dwell_max_s", AcquisitionSpec().dwell_max_s)),
                                     float(adaptive_min_s))
    else:
        for key in ("dwell", *ADAPTIVE_DWELL_FIELDS):
            acq.pop(key, None)
        acq["dwell_s"] = float(dwell_s)
    data["acquisition"] = acq
    label = setting_label(dwell_s, adaptive_min_s)
    data["description"] = f"{data.get('description', '')} [{label}]".strip()
    return parse_scenario(dump_toml(data), scenario.source)


@dataclass(frozen=True)
class DwellRow:
    """One setting over its seeds (mean and sample spread; None where no run finished)."""

    setting: str
    dwell_s: float | None  # the fixed dwell, None for the adaptive rule
    runs: int  # campaigns that finished
    lab_s_mean: float | None
    dwell_used_s_mean: float | None  # per measured point, over all runs
    dwell_used_s_max: float | None
    mae_db_mean: float | None
    mae_db_std: float | None
    repeat_mae_db_mean: float | None  # consecutive seeds' runs compared point by point
    repeat_mae_db_std: float | None
    failed: int = 0


def _stat(values: Sequence[float | None]) -> tuple[float | None, float | None]:
    v = [x for x in values if x is not None and math.isfinite(x)]
    if not v:
        return None, None
    return float(np.mean(v)), float(np.std(v))


def _records(run_dir: str) -> tuple[PointRecord, ...]:
    return read_journal(RunLayout(Path(run_dir)).journal).records


#: A setting: (fixed dwell s, None) or (None, adaptive dwell_min_s override or None).
Setting = tuple[float | None, float | None]


def dwell_rows(settings: Sequence[Setting], results: Sequence[dict[str, Any]]) -> list[DwellRow]:
    """Aggregate the results (``key`` = (setting index, label, seed index)) per setting."""
    rows = []
    for c, (dwell_s, adaptive_min_s) in enumerate(settings):
        runs = sorted((r for r in results if r["key"][0] == c), key=lambda r: r["key"][2])
        ok = [r for r in runs if not r.get("error")]
        records = [_records(r["run_dir"]) for r in ok]
        dwells = [p.dwell_s for rs in records for p in rs if p.valid]
        repeats = [repeat_scan_mae(a, b).mae_db for a, b in zip(records, records[1:])]
        rows.append(DwellRow(
            setting=setting_label(dwell_s, adaptive_min_s), dwell_s=dwell_s, runs=len(ok),
            lab_s_mean=_stat([r["estimated_lab_s"] for r in ok])[0],
            dwell_used_s_mean=float(np.mean(dwells)) if dwells else None,
            dwell_used_s_max=float(np.max(dwells)) if dwells else None,
            mae_db_mean=_stat([r["mae_db"] for r in ok])[0],
            mae_db_std=_stat([r["mae_db"] for r in ok])[1],
            repeat_mae_db_mean=_stat(repeats)[0], repeat_mae_db_std=_stat(repeats)[1],
            failed=len(runs) - len(ok)))
    return rows


@dataclass(frozen=True)
class DwellStudyResult:
    scenario: str
    seeds: int
    seed: int
    day: int
    rows: tuple[DwellRow, ...]
    results: tuple[dict[str, Any], ...]
    out_dir: Path | None

    def row(self, setting: str) -> DwellRow:
        return next(r for r in self.rows if r.setting == setting)

    def to_json_dict(self) -> dict[str, Any]:
        return {"scenario": self.scenario, "seeds": self.seeds, "seed": self.seed,
                "day": self.day, "rows": [asdict(r) for r in self.rows],
                "runs": [{k: v for k, v in r.items() if k != "run_dir"} for r in self.results]}


def dwell_table_markdown(rows: Sequence[DwellRow]) -> str:
    lines = ["| setting | runs | lab time min | dwell used s (mean / max) | MAE dB (mean +- sd) | "
             "repeat-scan MAE dB (mean +- sd) |", "|---|---:|---:|---:|---:|---:|"]
    for r in rows:
        lab = None if r.lab_s_mean is None else r.lab_s_mean / 60.0
        lines.append(f"| {r.setting} | {count_with_faults(r.runs, r.failed)} | {fixed(lab, 1)} | "
                     f"{fixed(r.dwell_used_s_mean, 2)} / {fixed(r.dwell_used_s_max, 2)} | "
                     f"{mean_plus_minus_sd(r.mae_db_mean, r.mae_db_std, 3)} | "
                     f"{mean_plus_minus_sd(r.repeat_mae_db_mean, r.repeat_mae_db_std, 3)} |")
    return "\n".join(lines)


def write_dwell_plot(rows: Sequence[DwellRow], path: Path, title: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7.5, 4.5))
    for attr, std_attr, name, marker in (("mae_db_mean", "mae_db_std", "MAE vs reference", "o"),
                                         ("repeat_mae_db_mean", "repeat_mae_db_std",
                                          "repeat-scan MAE", "s")):
        shown = [r for r in rows if r.lab_s_mean is not None and getattr(r, attr) is not None]
        fixed = [r for r in shown if r.dwell_s is not None]
        adaptive = [r for r in shown if r.dwell_s is None]
        line = ax.errorbar([r.lab_s_mean / 60.0 for r in fixed], [getattr(r, attr) for r in fixed],
                           yerr=[getattr(r, std_attr) or 0.0 for r in fixed], marker=marker,
                           capsize=3, label=f"{name}, fixed dwell")
        for r in fixed:
            ax.annotate(f"{r.dwell_s:g} s", (r.lab_s_mean / 60.0, getattr(r, attr)),
                        textcoords="offset points", xytext=(4, 4), fontsize=7)
        for r in adaptive:
            ax.errorbar([r.lab_s_mean / 60.0], [getattr(r, attr)], yerr=[getattr(r, std_attr) or 0.0],
                        marker="*", markersize=12, capsize=3, ls="none",
                        color=line[0].get_color(), label=f"{name}, adaptive")
    ax.set_xlabel("lab time (min)")
    ax.set_ylabel("dB")
    ax.set_title(title, fontsize=9)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    save_figure(fig, path)
    plt.close(fig)


@dataclass(frozen=True)
class DwellStudyOptions:
    """The settings a dwell study compares and the runs of each.

    ``adaptive_min_s`` adds adaptive settings with these ``dwell_min_s`` (a floor trades lab
    time for a MAX-HOLD bias closer to a long dwell's)."""

    dwells_s: Sequence[float] = DEFAULT_DWELLS_S
    adaptive: bool = True
    adaptive_min_s: Sequence[float] = ()
    seeds: int = DEFAULT_SEEDS  # noise seeds per setting, from ``seed``
    seed: int = 0
    day: int = 0
    scheduler: str | None = None  # a running Dask scheduler; None: a LocalCluster
    workers: int | None = None


def _settings(o: DwellStudyOptions) -> list[Setting]:
    """The (fixed dwell, adaptive floor) settings, refused when out of range or none."""
    if not 2 <= o.seeds <= MAX_SEEDS:
        raise ScenarioError("<dwell-study>", "seeds", f"must be in 2..{MAX_SEEDS} (a repeat scan "
                            f"needs two), got {o.seeds}")
    for name, values in (("dwells", o.dwells_s), ("adaptive_min_s", o.adaptive_min_s)):
        bad = next((d for d in values if isinstance(d, bool) or not isinstance(d, (int, float))
                    or not 0 < d <= 3600), None)
        if bad is not None:
            raise ScenarioError("<dwell-study>", name, f"each dwell must be in (0, 3600] s, got "
                                f"{bad!r}")
    settings: list[Setting] = [(float(d), None) for d in o.dwells_s]
    settings += ([(None, None)] if o.adaptive else []) + [(None, float(m))
                                                          for m in o.adaptive_min_s]
    if not settings:
        raise ScenarioError("<dwell-study>", "dwells", "no setting to study: give dwells or "
                            "keep the adaptive rule")
    return settings


def run_dwell_study(scenario: Scenario, options: DwellStudyOptions = DwellStudyOptions(), *,
                    out_dir: str | Path | None = None,
                    progress: Callable[[int, int], None] | None = None) -> DwellStudyResult:
    """The dwell study (module docstring); writes dwell_study.{json,md,png} if ``out_dir``.

    The run directories are kept under ``out_dir/runs`` (else in a temporary directory that is
    removed once the repeat-scan MAE has been read from them).
    """
    o = options
    settings = _settings(o)
    tmp = None if out_dir is not None else tempfile.mkdtemp(prefix="raptar-dwell-")
    runs_root = Path(out_dir) / "runs" if out_dir is not None else Path(tmp)
    try:
        tasks = []
        for c, (dwell_s, min_s) in enumerate(settings):
            variant = dwell_variant(scenario, dwell_s, min_s)
            label = setting_label(dwell_s, min_s)
            slug = label.replace(", ", "-").replace(" ", "-")
            for i in range(o.seeds):
                tasks.append(CampaignTask((c, label, i), variant.text, variant.source, o.seed + i,
                                          o.day, str(runs_root / f"{slug}-seed{o.seed + i}")))
        results = run_tasks(tasks, scheduler=o.scheduler, workers=o.workers,
                            progress=progress)
        rows = tuple(dwell_rows(settings, results))
    finally:
        if tmp is not None:
            shutil.rmtree(tmp, ignore_errors=True)
    result = DwellStudyResult(scenario.name, o.seeds, o.seed, o.day, rows, tuple(results),
                              None if out_dir is None else Path(out_dir))
    if out_dir is not None:
        write_dwell_outputs(result, Path(out_dir))
    return result


def write_dwell_outputs(result: DwellStudyResult, out: Path) -> None:
    out.mkdir(parents=True, exist_ok=True)
    write_json_atomic(out / "dwell_study.json", result.to_json_dict())
    title = (f"{result.scenario}: {result.seeds} seeds per setting (from {result.seed}), "
             f"day {result.day}")
    write_dwell_plot(result.rows, out / "dwell_study.png", title)
    faults = [r for r in result.results if r.get("error")]
    fault_text = "".join(f"- {r['key'][1]} seed {r['seed']}: {r['error']}\n" for r in faults)
    write_text_atomic(out / "dwell_study.md", (
        f"# Dwell study: {title}\n\n"
        "Lab time, the dwell used per point, MAE against the twin's free-space reference and "
        "repeat-scan MAE (runs of consecutive seeds compared) per dwell setting.\n\n"
        f"{dwell_table_markdown(result.rows)}\n\n![accuracy against lab time](dwell_study.png)\n"
        + (f"\n## Faulted campaigns (left out of the statistics)\n\n{fault_text}" if faults else "")))
