"""Twin fidelity: the repeatability protocol (Table V) and ``reproduce`` (Tables V-VII).

Repeatability protocol, for one scenario under one profile:

* **intra-day**: ``n_intra`` campaigns on the same as-built day (same day seed), each with its
  own noise seed; repeatability = mean repeat-scan MAE over all pairs of them (``compare``'s
  metric, point by point);
* **day-to-day**: the first intra-day scan plus one scan on each of ``n_days - 1`` further days
  (new day seeds: re-initialization, a new calibration draw); day-to-day = mean repeat-scan MAE
  over all pairs of scans from different days.

Table VI/VII metrics of a configuration are the means over its intra-day scans.

``reproduce`` runs the paper's four Table IV configurations with the ``semi_anechoic_lab`` profile
(protocol above) and with the ``manual_probe_station`` profile (``n_manual`` scans), and writes
Tables V, VI and VII side by side with the paper's numbers and the differences, plus
the fidelity targets with a verdict -- and, where a target is missed, the physical reason --
to ``reproduce.md`` / ``reproduce.json`` in the output directory. All run directories are kept
under ``runs/`` (each a complete, reproducible ``raptar-twin run`` directory).
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from raptar_twin.scenario.impairments import (
    CHAIN_LEVEL_ERROR_DB,
    MANUAL_PROBE_STATION,
    SEMI_ANECHOIC_LAB,
    apply_profile,
)
from raptar_twin.scenario.spec import Scenario
from raptar_twin.studies.sweep import CampaignTask, run_tasks

# --- the paper's numbers (Tables V-VII) -----------------------------------------------------------

TABLE_IV = ("table4_4cm_15deg", "table4_5cm_10deg", "table4_8cm_20deg", "table4_15cm_15deg")
LABELS = {"table4_4cm_15deg": "4 cm / 15 deg", "table4_5cm_10deg": "5 cm / 10 deg (riser)",
          "table4_8cm_20deg": "8 cm / 20 deg", "table4_15cm_15deg": "15 cm / 15 deg"}


@dataclass(frozen=True)
class PaperRow:
    mae_db: float
    rmse_db: float
    pearson: float
    snr_db: float
    max_prx_dbm: float
    peak_theta_deg: float
    manual_mae_db: float
    median_abs_db: float
    max_abs_db: float


PAPER: dict[str, PaperRow] = {
    "table4_4cm_15deg": PaperRow(1.41, 1.71, 0.988, 39.5, -26.3, 15.0, 2.22, 1.66, 5.2),
    "table4_5cm_10deg": PaperRow(1.58, 1.87, 0.981, 37.2, -27.8, 10.0, 1.67, 1.85, 6.1),
    "table4_8cm_20deg": PaperRow(1.23, 1.43, 0.995, 41.7, -29.0, 20.0, 1.79, 1.18, 3.5),
    "table4_15cm_15deg": PaperRow(1.19, 1.34, 0.997, 44.0, -30.0, 15.0, 1.52, 1.11, 2.9),
}
PAPER_REPEATABILITY_DB = (0.16, 0.19)  # Table V, intra-day, range over the configurations
PAPER_DAY_TO_DAY_DB = (0.18, 0.24)

# Fidelity targets: how close the twin must come to the paper.
MAE_TOLERANCE_DB = 0.3
PEARSON_MIN = 0.98
REPEATABILITY_TOLERANCE_DB = 0.1
MANUAL_REDUCTION_4CM = 36.5  # percent, (manual - automated) / manual at 4 cm
MANUAL_REDUCTION_TOLERANCE = 10.0  # percentage points


def distance_to_range(value: float, low: float, high: float) -> float:
    """0 inside [low, high], else the distance to the nearest end."""
    return max(low - value, 0.0, value - high)


# --- protocol --------------------------------------------------------------------------------------

@dataclass(frozen=True)
class TrialPlan:
    profile: str
    scenario: str
    label: str  # "intra<i>" or "day<k>"
    seed: int
    day: int
    run_dir: str


def protocol_plans(scenario_name: str, profile: str, out_dir: Path, n_intra: int, n_days: int,
                   seed: int = 0, day: int = 0) -> list[TrialPlan]:
    """Intra-day scans (day ``day``, seeds seed..) then one scan per further day."""
    if n_intra < 1 or n_days < 1:
        raise ValueError("n_intra and n_days must be >= 1")
    base = out_dir / "runs" / profile / scenario_name
    plans = [TrialPlan(profile, scenario_name, f"intra{i}", seed + i, day, str(base / f"intra{i}"))
             for i in range(n_intra)]
    plans += [TrialPlan(profile, scenario_name, f"day{k}", seed + n_intra + k - 1, day + k,
                        str(base / f"day{k}")) for k in range(1, n_days)]
    return plans


def _records(run_dir: str):
    from raptar_twin.campaign.journal import JOURNAL_NAME, read_journal

    return read_journal(Path(run_dir) / JOURNAL_NAME).records


def mean_repeat_mae(run_dirs: Sequence[str], pairs: Sequence[tuple[int, int]]) -> float | None:
    from raptar_twin.analysis.metrics import repeat_scan_mae

    if not pairs:
        return None
    records = {i: _records(run_dirs[i]) for i in {i for p in pairs for i in p}}
    values = [repeat_scan_mae(records[a], records[b]).mae_db for a, b in pairs]
    values = [v for v in values if v is not None]
    return float(np.mean(values)) if values else None


@dataclass(frozen=True)
class ConfigResult:
    """One configuration under one profile: mean metrics of its intra-day scans."""

    scenario: str
    profile: str
    trials: int
    metrics: dict[str, float | None]
    metrics_std: dict[str, float | None]
    repeatability_db: float | None
    day_to_day_db: float | None
    lab_minutes: float | None
    runs: tuple[dict[str, Any], ...] = field(repr=False, default=())


_METRIC_KEYS = ("mae_db", "rmse_db", "pearson", "snr_db", "max_prx_dbm", "peak_theta_deg",
                "median_abs_db", "max_abs_db", "coverage")


def summarize(scenario: str, profile: str, plans: Sequence[TrialPlan],
              results: Sequence[dict[str, Any]]) -> ConfigResult:
    """Means over the finished intra-day scans; faulted scans (``error``) are left out."""
    done = [i for i, r in enumerate(results) if not r.get("error")]
    intra = [i for i in done if plans[i].label.startswith("intra")]
    metrics, spread = {}, {}
    for k in _METRIC_KEYS:
        vals = [results[i][k] for i in intra if results[i].get(k) is not None]
        metrics[k] = float(np.mean(vals)) if vals else None
        spread[k] = float(np.std(vals)) if vals else None
    dirs = [p.run_dir for p in plans]
    repeat = mean_repeat_mae(dirs, list(itertools.combinations(intra, 2)))
    days = intra[:1] + [i for i in done if plans[i].label.startswith("day")]
    day_pairs = [(a, b) for a, b in itertools.combinations(days, 2) if plans[a].day != plans[b].day]
    day_to_day = mean_repeat_mae(dirs, day_pairs)
    lab = [results[i]["estimated_lab_s"] for i in intra if results[i].get("estimated_lab_s")]
    return ConfigResult(scenario, profile, len(intra), metrics, spread, repeat, day_to_day,
                        float(np.mean(lab)) / 60.0 if lab else None,
                        tuple(dict(r, label=p.label) for p, r in zip(plans, results)))


def plan_tasks(plans: Sequence[TrialPlan], scenarios: dict[tuple[str, str], Scenario]) -> list[CampaignTask]:
    tasks = []
    for i, p in enumerate(plans):
        s = scenarios[(p.profile, p.scenario)]
        tasks.append(CampaignTask((i, p.profile, p.scenario, p.label), s.text, s.source, p.seed,
                                  p.day, p.run_dir))
    return tasks


# --- reproduce -------------------------------------------------------------------------------------

@dataclass(frozen=True)
class Target:
    name: str
    config: str
    twin: float | None
    paper: str
    ok: bool
    reason: str = ""


@dataclass(frozen=True)
class ReproduceResult:
    automated: dict[str, ConfigResult]
    manual: dict[str, ConfigResult]
    targets: tuple[Target, ...]
    settings: dict[str, Any]

    def to_json_dict(self) -> dict[str, Any]:
        def cr(c: ConfigResult) -> dict[str, Any]:
            d = asdict(c)
            d["runs"] = [{k: v for k, v in r.items()} for r in c.runs]
            return d

        return {"settings": self.settings,
                "automated": {k: cr(v) for k, v in self.automated.items()},
                "manual": {k: cr(v) for k, v in self.manual.items()},
                "targets": [asdict(t) for t in self.targets],
                "paper": {k: asdict(v) for k, v in PAPER.items()},
                "paper_table_v": {"repeatability_db": PAPER_REPEATABILITY_DB,
                                  "day_to_day_db": PAPER_DAY_TO_DAY_DB}}


def manual_reduction_percent(automated_mae: float | None, manual_mae: float | None) -> float | None:
    if automated_mae is None or manual_mae is None or manual_mae <= 0:
        return None
    return 100.0 * (manual_mae - automated_mae) / manual_mae


# Why a target can be missed: the twin's physics, stated once (used in the report).
REASONS = {
    "manual_reduction": (
        "The twin's hand-placement penalty is set by the horn's near field. At 4 cm the 30 mm "
        "E-plane aperture is at Fresnel number ~1 from the DUT, where the on-axis coupling sits "
        "near a Fresnel minimum: a horn displaced sideways or tilted by hand *gains* coupling on "
        "average (aperture integral: about +0.5 dB for 2 mm, +0.25 dB for 2 deg), which, with "
        "the chain's level below the reference, partly cancels the common offset instead of "
        "adding to it. From 5 cm on, the coupling narrows toward the horn's beam and the same "
        "placement errors cost what the paper reports (see the manual table). Larger hand "
        "errors raise the 8-15 cm penalties long before the 4 cm one, so no single operator "
        "model reaches the published 4 cm penalty; it needs a short-range mechanism of manual "
        "operation the twin does not model (the operator's hand and the hand-held cable within "
        "a few centimetres of the DUT)."),
    "mae": ("the twin's MAE is set by physics shared by all configurations (MAX-HOLD statistics, "
            "installation scatterers, pose errors, one chain level error); no per-configuration "
            "term exists to close the remaining difference"),
    "pearson": ("the correlation is limited by the installed-pattern ripple relative to the "
                "reference's spread over this grid"),
    "repeatability": ("intra-day repeatability is the receiver stability and DUT drift, which "
                      "are the same for every configuration"),
    "day_to_day": ("day-to-day adds the DUT re-seating and horn roll of one re-installation, the "
                   "same tolerances for every configuration"),
}


def evaluate_targets(automated: dict[str, ConfigResult],
                     manual: dict[str, ConfigResult]) -> list[Target]:
    out: list[Target] = []
    for name, paper in PAPER.items():
        a = automated.get(name)
        if a is None:
            continue
        mae = a.metrics.get("mae_db")
        ok = mae is not None and abs(mae - paper.mae_db) <= MAE_TOLERANCE_DB
        out.append(Target("MAE within 0.3 dB of Table VI", name, mae, f"{paper.mae_db:.2f}", ok,
                          "" if ok else REASONS["mae"]))
        rho = a.metrics.get("pearson")
        ok = rho is not None and rho >= PEARSON_MIN
        out.append(Target("rho >= 0.98", name, rho, f"{paper.pearson:.3f}", ok,
                          "" if ok else REASONS["pearson"]))
        for attr, rng, key in (("repeatability_db", PAPER_REPEATABILITY_DB, "repeatability"),
                               ("day_to_day_db", PAPER_DAY_TO_DAY_DB, "day_to_day")):
            v = getattr(a, attr)
            ok = v is not None and distance_to_range(v, *rng) <= REPEATABILITY_TOLERANCE_DB
            out.append(Target(f"{key.replace('_', '-')} within 0.1 dB of Table V", name, v,
                              f"{rng[0]:.2f}-{rng[1]:.2f}", ok, "" if ok else REASONS[key]))
    a, m = automated.get(TABLE_IV[0]), manual.get(TABLE_IV[0])
    if a is not None and m is not None:
        red = manual_reduction_percent(a.metrics.get("mae_db"), m.metrics.get("mae_db"))
        ok = red is not None and abs(red - MANUAL_REDUCTION_4CM) <= MANUAL_REDUCTION_TOLERANCE
        out.append(Target("manual MAE reduction at 4 cm within 10 points of 36.5 %", TABLE_IV[0],
                          red, f"{MANUAL_REDUCTION_4CM:.1f} %", ok,
                          "" if ok else REASONS["manual_reduction"]))
    return out


def run_reproduce(out_dir: str | Path, *, scenario_dir: str | Path | None = None,
                  scenarios: Sequence[str] = TABLE_IV, n_intra: int = 3, n_days: int = 3,
                  n_manual: int = 2, seed: int = 0, day: int = 0, scheduler: str | None = None,
                  workers: int | None = None, extra: dict | None = None,
                  progress: Callable[[int, int], None] | None = None) -> ReproduceResult:
    """Run everything (one Dask batch), summarize, evaluate targets, write the report.

    ``scenario_dir``: where the Table IV scenarios are read (default: the shipped ones)."""
    from raptar_twin.scenario.spec import load_scenario

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    profiled: dict[tuple[str, str], Scenario] = {}
    plans: list[TrialPlan] = []
    for name in scenarios:
        base = load_scenario(name if scenario_dir is None else Path(scenario_dir) / f"{name}.toml")
        for prof in (SEMI_ANECHOIC_LAB, MANUAL_PROBE_STATION):
            profiled[(prof.name, name)] = apply_profile(base, prof, extra=extra)
        plans += protocol_plans(name, SEMI_ANECHOIC_LAB.name, out, n_intra, n_days, seed, day)
        plans += protocol_plans(name, MANUAL_PROBE_STATION.name, out, n_manual, 1, seed, day)
    results = run_tasks(plan_tasks(plans, profiled), scheduler=scheduler, workers=workers,
                        progress=progress)
    automated, manual = {}, {}
    for name in scenarios:
        for prof, store in ((SEMI_ANECHOIC_LAB.name, automated), (MANUAL_PROBE_STATION.name, manual)):
            idx = [i for i, p in enumerate(plans) if p.profile == prof and p.scenario == name]
            store[name] = summarize(name, prof, [plans[i] for i in idx], [results[i] for i in idx])
    targets = tuple(evaluate_targets(automated, manual))
    settings = {"n_intra": n_intra, "n_days": n_days, "n_manual": n_manual, "seed": seed, "day": day,
                "scenarios": list(scenarios), "extra": extra or {}}
    result = ReproduceResult(automated, manual, targets, settings)
    write_reproduce_report(result, out)
    return result


# --- report ----------------------------------------------------------------------------------------

def _f(v: float | None, digits: int = 2) -> str:
    if v is None or (isinstance(v, float) and not math.isfinite(v)):
        return "-"
    s = f"{v:.{digits}f}"
    return "0." + "0" * digits if s.startswith("-") and float(s) == 0 else s


def _d(twin: float | None, paper: float | None, digits: int = 2) -> str:
    if twin is None or paper is None:
        return "-"
    return f"{twin - paper:+.{digits}f}"


def _table(header: Sequence[str], rows: Sequence[Sequence[str]]) -> str:
    lines = ["| " + " | ".join(header) + " |", "|" + "|".join("---" for _ in header) + "|"]
    lines += ["| " + " | ".join(r) + " |" for r in rows]
    return "\n".join(lines)


def tables_markdown(result: ReproduceResult) -> str:
    auto, man = result.automated, result.manual
    names = [n for n in TABLE_IV if n in auto]
    parts = []
    rows = []
    for n in names:
        a = auto[n]
        rows.append([LABELS[n], _f(a.repeatability_db), f"{PAPER_REPEATABILITY_DB[0]:.2f}-"
                     f"{PAPER_REPEATABILITY_DB[1]:.2f}",
                     _f(distance_to_range(a.repeatability_db, *PAPER_REPEATABILITY_DB)
                        if a.repeatability_db is not None else None),
                     _f(a.day_to_day_db), f"{PAPER_DAY_TO_DAY_DB[0]:.2f}-{PAPER_DAY_TO_DAY_DB[1]:.2f}",
                     _f(distance_to_range(a.day_to_day_db, *PAPER_DAY_TO_DAY_DB)
                        if a.day_to_day_db is not None else None),
                     _f(a.lab_minutes, 0)])
    parts.append("## Table V: repeatability (repeat-scan MAE, dB)\n\n" + _table(
        ["config", "intra-day twin", "paper", "off range", "day-to-day twin", "paper", "off range",
         "scan min"], rows))
    rows = []
    for n in names:
        a, p = auto[n].metrics, PAPER[n]
        rows.append([LABELS[n]] + [f"{_f(a[k], dg)} / {_f(pv, dg)} ({_d(a[k], pv, dg)})" for k, pv, dg in (
            ("mae_db", p.mae_db, 2), ("rmse_db", p.rmse_db, 2), ("pearson", p.pearson, 3),
            ("snr_db", p.snr_db, 1), ("max_prx_dbm", p.max_prx_dbm, 1),
            ("peak_theta_deg", p.peak_theta_deg, 0))])
    parts.append("## Table VI: automated vs reference, twin / paper (difference)\n\n" + _table(
        ["config", "MAE dB", "RMSE dB", "rho", "SNR dB", "max P_rx dBm", "peak theta deg"], rows))
    rows = []
    for n in names:
        a, p = auto[n].metrics, PAPER[n]
        rows.append([LABELS[n], f"{_f(a['median_abs_db'])} / {_f(p.median_abs_db)} "
                     f"({_d(a['median_abs_db'], p.median_abs_db)})",
                     f"{_f(a['max_abs_db'], 1)} / {_f(p.max_abs_db, 1)} ({_d(a['max_abs_db'], p.max_abs_db, 1)})"])
    parts.append("## Table VII: |error| distribution, twin / paper (difference)\n\n" + _table(
        ["config", "median |e| dB", "max |e| dB"], rows))
    rows = []
    for n in names:
        if n not in man:
            continue
        am, mm = auto[n].metrics.get("mae_db"), man[n].metrics.get("mae_db")
        red_t = manual_reduction_percent(am, mm)
        red_p = manual_reduction_percent(PAPER[n].mae_db, PAPER[n].manual_mae_db)
        rows.append([LABELS[n], f"{_f(mm)} / {_f(PAPER[n].manual_mae_db)} ({_d(mm, PAPER[n].manual_mae_db)})",
                     f"{_f(red_t, 1)} / {_f(red_p, 1)} ({_d(red_t, red_p, 1)})",
                     _f(man[n].metrics.get("pearson"), 3)])
    parts.append("## Manual baseline (manual_probe_station), twin / paper (difference)\n\n" + _table(
        ["config", "manual MAE dB", "automation's MAE reduction %", "manual rho"], rows))
    return "\n\n".join(parts)


def targets_markdown(targets: Sequence[Target]) -> str:
    rows = [[t.name, LABELS.get(t.config, t.config), _f(t.twin, 3), t.paper,
             "ok" if t.ok else "MISSED"] for t in targets]
    text = "## Targets\n\n" + _table(["target", "config", "twin", "paper", "verdict"], rows)
    missed = {}
    for t in targets:
        if not t.ok:
            missed.setdefault(t.reason, []).append(f"{t.name} ({LABELS.get(t.config, t.config)})")
    if missed:
        text += "\n\n### Where the physics does not allow a target\n"
        for reason, which in missed.items():
            text += f"\n- **{'; '.join(which)}**: {reason}\n"
    return text


NOTES = """## Notes on the columns without a target

- **SNR**: the paper's noise floors (max P_rx - SNR) differ by 9 dB between the configurations
  (-65.8 / -65.0 / -70.7 / -74.0 dBm), i.e. they were taken under different instrument conditions;
  one PXA has one floor, and the twin uses their median (see the profile), so its SNR follows the
  received level instead.
- **max P_rx**: one absolute level for the lab (the median of the published maxima); the
  differences between configurations are the near-field horn's: its coupling rises with range,
  which almost cancels 1/r^2 between 4 and 15 cm, flatter than the published 3.7 dB drop.
- **peak theta**: the installed DUT beam (tilted 15 deg, ~75 deg wide) is flat within ~0.5 dB
  between broadside and 15-20 deg in the reference, so the installed-pattern ripple decides
  whether the measured maximum lands on the theta = 0 ring or on the tilt.
- **Table VII**: the twin's errors are a common level offset plus pattern ripple; a real
  campaign adds occasional outliers the twin has no mechanism for, so compare medians and maxima
  with that in mind.
"""


def profiles_markdown() -> str:
    out = []
    for prof in (SEMI_ANECHOIC_LAB, MANUAL_PROBE_STATION):
        rows = [[g, f, v, why] for g, f, v, why in prof.table_rows()]
        out.append(f"### {prof.name}: {prof.description}\n\n" + _table(
            ["group", "field", "value", "why"], rows))
    return "## Profiles (identical for every configuration)\n\n" + "\n\n".join(out)


def write_reproduce_report(result: ReproduceResult, out: Path) -> None:
    from raptar_twin.files import write_json_atomic

    s = result.settings
    head = (f"# raptar-twin reproduce: twin vs the paper (Tables V-VII)\n\n"
            f"Automated: `semi_anechoic_lab`, {s['n_intra']} intra-day scans + "
            f"{s['n_days'] - 1} further days per configuration; manual: `manual_probe_station`, "
            f"{s['n_manual']} scans. Seeds from {s['seed']}, day {s['day']}. Metrics are the mean "
            f"over the intra-day scans; the chain level error of the lab is "
            f"{CHAIN_LEVEL_ERROR_DB:+.2f} dB (see the profile).\n")
    faults = [(c.profile, c.scenario, r) for store in (result.automated, result.manual)
              for c in store.values() for r in c.runs if r.get("error")]
    fault_text = ("## Faulted campaigns (left out of the means)\n\n" + "".join(
        f"- {p} / {n} / {r['label']} (seed {r['seed']}, day {r['day']}): {r['error']}\n"
        for p, n, r in faults)) if faults else ""
    text = "\n\n".join([x for x in (head, tables_markdown(result), targets_markdown(result.targets),
                                      fault_text, NOTES, profiles_markdown()) if x]) + "\n"
    write_json_atomic(out / "reproduce.json", result.to_json_dict())
    tmp = out / ".reproduce.md.tmp"
    tmp.write_text(text)
    tmp.replace(out / "reproduce.md")
