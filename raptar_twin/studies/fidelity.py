"""Twin fidelity against the paper: the repeatability protocol (Table V), the targets, the
held-out test.

Repeatability protocol, for one scenario under one profile:

* **intra-day**: ``n_intra`` campaigns on the same as-built day (same day seed), each with its
  own noise seed; repeatability = mean repeat-scan MAE over all pairs of them (``compare``'s
  metric, point by point);
* **day-to-day**: the first intra-day scan plus one scan on each of ``n_days - 1`` further days
  (new day seeds: re-initialization, a new calibration draw); day-to-day = mean repeat-scan MAE
  over all pairs of scans from different days.

Table VI/VII metrics of a configuration are the means over its intra-day scans.

What makes the comparison honest rather than a fit:

* **As-built draws.** The lab's bracket is one draw within its +-2 mm / +-1 deg tolerance, and
  which draw decides targets. The protocol runs once per draw (``n_draws``, the rig's
  ``placement.bracket_seed`` = 0, 1, ...; draw 0 is the profile's own bracket), and every twin
  figure is the mean and spread over the draws, each draw's value the mean over its intra-day
  scans; a target's verdict is on the mean, with the number of draws that pass it.
* **Held-out configurations.** The one constant of the profile fitted to the paper's Tables VI-VII
  is the common chain level. For each of the six ways to pick two configurations, the level is
  fitted to their published MAE and the other two are predicted; the score is against the
  constant baseline (the mean of the two fitted configurations' published MAE) and the rank
  correlation of the twin's configuration MAE with the paper's (the level stays on the profile's
  side of the reference: the measurement below it). A level change of d dB shifts
  every reading by d (the chain level multiplies the tone ahead of the receiver noise, and the
  points sit 20-45 dB above it), so a configuration's MAE at another level is its measured
  errors shifted by d -- no campaign is rerun.
* **Inputs and outputs.** Each reproduced figure is labelled: an *input* is set by a constant
  sized to a published number (it agrees by construction), an *output* is produced by the
  modelled physics.

The paper's numbers are carried here (``PAPER``, ``PAPER_REPEATABILITY_DB``,
``PAPER_DAY_TO_DAY_DB``), not read at run time. The study that runs all of it is
:mod:`raptar_twin.studies.reproduce`.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from raptar_twin.errors import InvalidSetting
from raptar_twin.run_layout import RunLayout
from raptar_twin.scenario.impairments import CHAIN_LEVEL_ERROR_DB
from raptar_twin.scenario.spec import Scenario
from raptar_twin.studies.dask_runner import CampaignTask
from raptar_twin.studies.residual_statistics import rms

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

DEFAULT_DRAWS = 10  # as-built bracket draws of the automated protocol
# Search interval of the held-out level fit (dB, relative to the profile's chain level).
LEVEL_SEARCH_DB = (-3.0, 3.0)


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
    draw: int | None = None  # the rig's bracket draw (None: the profile has no bracket draw)


def protocol_plans(scenario_name: str, profile: str, out_dir: Path, n_intra: int, n_days: int,
                   seed: int = 0, day: int = 0, draw: int | None = None) -> list[TrialPlan]:
    """Intra-day scans (day ``day``, seeds seed..) then one scan per further day.

    ``draw`` k > 0 is another lab: its noise seeds and days follow those of the draws before it
    (draw 0 and no draw use ``seed`` and ``day`` themselves), under ``draw<k>/``."""
    if n_intra < 1 or n_days < 1:
        raise InvalidSetting("n_intra and n_days must be >= 1")
    base = out_dir / "runs" / profile / scenario_name
    d = 0
    if draw is not None:
        base, d = base / f"draw{draw}", draw
    seed, day = seed + d * (n_intra + n_days - 1), day + d * n_days
    plans = [TrialPlan(profile, scenario_name, f"intra{i}", seed + i, day, str(base / f"intra{i}"),
                       draw) for i in range(n_intra)]
    plans += [TrialPlan(profile, scenario_name, f"day{k}", seed + n_intra + k - 1, day + k,
                        str(base / f"day{k}"), draw) for k in range(1, n_days)]
    return plans


def _records(run_dir: str):
    from raptar_twin.campaign.journal import read_journal

    return read_journal(RunLayout(Path(run_dir)).journal).records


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
    # Over as-built draws (``over_draws``): metrics_std and the two below are the spread over the
    # draws (one draw: the spread over its intra-day scans, and None here).
    draws: int = 1
    repeatability_std_db: float | None = None
    day_to_day_std_db: float | None = None
    per_draw: tuple[ConfigResult, ...] = field(repr=False, default=())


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
                        tuple(dict(r, label=p.label, draw=p.draw) for p, r in zip(plans, results)))


def _mean_std(values: Sequence[float | None]) -> tuple[float | None, float | None]:
    vals = [v for v in values if v is not None]
    return (float(np.mean(vals)), float(np.std(vals))) if vals else (None, None)


def over_draws(per_draw: Sequence[ConfigResult]) -> ConfigResult:
    """One configuration over its as-built draws: the mean of the draws' values and their spread."""
    first = per_draw[0]
    metrics, spread = {}, {}
    for k in _METRIC_KEYS:
        metrics[k], spread[k] = _mean_std([c.metrics.get(k) for c in per_draw])
    repeat, repeat_std = _mean_std([c.repeatability_db for c in per_draw])
    d2d, d2d_std = _mean_std([c.day_to_day_db for c in per_draw])
    lab, _ = _mean_std([c.lab_minutes for c in per_draw])
    return ConfigResult(first.scenario, first.profile, sum(c.trials for c in per_draw), metrics,
                        spread, repeat, d2d, lab, tuple(r for c in per_draw for r in c.runs),
                        len(per_draw), repeat_std, d2d_std, tuple(per_draw))


def plan_tasks(plans: Sequence[TrialPlan],
               scenarios: dict[tuple[str, str, int | None], Scenario]) -> list[CampaignTask]:
    tasks = []
    for i, p in enumerate(plans):
        s = scenarios[(p.profile, p.scenario, p.draw)]
        tasks.append(CampaignTask((i, p.profile, p.scenario, p.draw, p.label), s.text, s.source,
                                  p.seed, p.day, p.run_dir))
    return tasks


# --- targets and the held-out test's results -----------------------------------------------------

@dataclass(frozen=True)
class Target:
    name: str
    config: str
    twin: float | None  # the mean over the as-built draws
    paper: str
    ok: bool  # of the mean
    reason: str = ""
    draws_ok: int = 0  # draws whose own value meets the target
    draws: int = 0
    twin_std: float | None = None  # spread over the draws


@dataclass(frozen=True)
class HeldOutSplit:
    """The chain level fitted to two configurations' published MAE, the other two predicted."""

    fitted: tuple[str, str]
    held_out: tuple[str, str]
    level_db: float  # the fitted chain level error (the profile's: CHAIN_LEVEL_ERROR_DB)
    predicted_mae_db: tuple[float, float]
    paper_mae_db: tuple[float, float]
    baseline_mae_db: float  # the mean of the fitted configurations' published MAE
    twin_error_db: tuple[float, float]  # |predicted - paper|
    baseline_error_db: tuple[float, float]  # |baseline - paper|

    @property
    def twin_better(self) -> bool:
        return sum(self.twin_error_db) < sum(self.baseline_error_db)


@dataclass(frozen=True)
class HeldOutTest:
    """All six splits on the errors of every draw's intra-day scans, and per draw."""

    splits: tuple[HeldOutSplit, ...]
    twin_rms_db: float  # RMS over the twelve held-out predictions
    baseline_rms_db: float
    splits_twin_better: int
    level_all_db: float  # the level fitted to all four configurations
    twin_mae_db: dict[str, float]  # at the profile's level
    twin_mae_fitted_db: dict[str, float]  # at level_all_db
    spearman: float | None  # twin MAE (profile's level) vs the paper's, over the configurations
    spearman_fitted: float | None  # the same at level_all_db
    per_draw_twin_rms_db: tuple[float, ...] = ()
    per_draw_spearman: tuple[float | None, ...] = ()

    @property
    def beats_baseline(self) -> bool:
        return self.twin_rms_db < self.baseline_rms_db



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


def _target(name: str, config: str, paper: str, reason: str,
            value: Callable[[ConfigResult], float | None], passes: Callable[[float], bool],
            a: ConfigResult) -> Target:
    """The verdict on the mean over the draws, and how many draws pass on their own."""
    v = value(a)
    ok = v is not None and passes(v)
    draws = a.per_draw or (a,)
    each = [value(d) for d in draws]
    _, spread = _mean_std(each)
    return Target(name, config, v, paper, ok, "" if ok else reason,
                  sum(x is not None and passes(x) for x in each), len(draws),
                  spread if a.per_draw else None)


def evaluate_targets(automated: dict[str, ConfigResult],
                     manual: dict[str, ConfigResult]) -> list[Target]:
    out: list[Target] = []
    for name, paper in PAPER.items():
        a = automated.get(name)
        if a is None:
            continue
        out.append(_target("MAE within 0.3 dB of Table VI", name, f"{paper.mae_db:.2f}",
                           REASONS["mae"], lambda c: c.metrics.get("mae_db"),
                           lambda v, p=paper.mae_db: abs(v - p) <= MAE_TOLERANCE_DB, a))
        out.append(_target("rho >= 0.98", name, f"{paper.pearson:.3f}", REASONS["pearson"],
                           lambda c: c.metrics.get("pearson"), lambda v: v >= PEARSON_MIN, a))
        for attr, rng, key in (("repeatability_db", PAPER_REPEATABILITY_DB, "repeatability"),
                               ("day_to_day_db", PAPER_DAY_TO_DAY_DB, "day_to_day")):
            out.append(_target(f"{key.replace('_', '-')} within 0.1 dB of Table V", name,
                               f"{rng[0]:.2f}-{rng[1]:.2f}", REASONS[key],
                               lambda c, attr=attr: getattr(c, attr),
                               lambda v, rng=rng: distance_to_range(v, *rng)
                               <= REPEATABILITY_TOLERANCE_DB, a))
    a, m = automated.get(TABLE_IV[0]), manual.get(TABLE_IV[0])
    if a is not None and m is not None:
        manual_mae = m.metrics.get("mae_db")
        out.append(_target("manual MAE reduction at 4 cm within 10 points of 36.5 %", TABLE_IV[0],
                           f"{MANUAL_REDUCTION_4CM:.1f} %", REASONS["manual_reduction"],
                           lambda c: manual_reduction_percent(c.metrics.get("mae_db"), manual_mae),
                           lambda v: abs(v - MANUAL_REDUCTION_4CM) <= MANUAL_REDUCTION_TOLERANCE,
                           a))
    return out



# --- held-out configurations ----------------------------------------------------------------------

def scan_errors(run_dir: str | Path) -> np.ndarray:
    """error_db (measured - reference) of every valid point of a finished run directory."""
    from raptar_twin.analysis.metrics import errors_by_index
    from raptar_twin.analysis.reference_csv import load_reference_csv

    reference = load_reference_csv(RunLayout(Path(run_dir)).reference)
    errors = errors_by_index(_records(str(run_dir)), reference)
    return np.array([errors[i] for i in sorted(errors)], float)


def mae_at_level(scans: Sequence[np.ndarray], shift_db: float) -> float:
    """Mean over the scans of their MAE with every reading shifted by ``shift_db``."""
    return float(np.mean([np.mean(np.abs(e + shift_db)) for e in scans]))


def fit_level_shift(scans: dict[str, Sequence[np.ndarray]],
                    target_mae_db: dict[str, float]) -> float:
    """The common shift (dB) whose MAE best matches the targets (least squares over configurations).

    An MAE is reached with the measurement above or below the reference; the shift stays on the
    profile's side (below: the mean error of the configurations fitted stays <= 0), so a split
    cannot jump to the mirror-image level."""
    from scipy.optimize import minimize_scalar

    def cost(d: float) -> float:
        return sum((mae_at_level(scans[n], d) - target_mae_db[n]) ** 2 for n in target_mae_db)

    pooled = np.concatenate([e for n in target_mae_db for e in scans[n]])
    high = min(LEVEL_SEARCH_DB[1], -float(np.mean(pooled)))
    grid = np.arange(LEVEL_SEARCH_DB[0], high + 1e-9, 0.01)
    best = float(grid[int(np.argmin([cost(d) for d in grid]))])
    res = minimize_scalar(cost, bounds=(best - 0.01, min(best + 0.01, high)), method="bounded",
                          options={"xatol": 1e-5})
    return float(res.x) if res.fun <= cost(best) else best


def spearman(a: Sequence[float], b: Sequence[float]) -> float | None:
    from scipy.stats import spearmanr

    if len(a) < 3:
        return None
    rho = float(spearmanr(a, b).statistic)
    return rho if math.isfinite(rho) else None


def _splits(scans: dict[str, Sequence[np.ndarray]]) -> tuple[list[HeldOutSplit], float, float]:
    names = [n for n in TABLE_IV if n in scans]
    splits = []
    for fitted in itertools.combinations(names, 2):
        held = tuple(n for n in names if n not in fitted)
        shift = fit_level_shift(scans, {n: PAPER[n].mae_db for n in fitted})
        pred = tuple(mae_at_level(scans[n], shift) for n in held)
        paper = tuple(PAPER[n].mae_db for n in held)
        base = float(np.mean([PAPER[n].mae_db for n in fitted]))
        splits.append(HeldOutSplit(fitted, held, CHAIN_LEVEL_ERROR_DB + shift, pred, paper, base,
                                   tuple(abs(p - q) for p, q in zip(pred, paper)),
                                   tuple(abs(base - q) for q in paper)))
    twin = [e for sp in splits for e in sp.twin_error_db]
    base = [e for sp in splits for e in sp.baseline_error_db]
    return splits, rms(twin), rms(base)


def held_out_test(scans: dict[str, Sequence[np.ndarray]],
                  per_draw: Sequence[dict[str, Sequence[np.ndarray]]] = ()) -> HeldOutTest | None:
    """The six two-against-two splits on ``scans`` (configuration -> intra-day scan errors at the
    profile's level, all draws), and the held-out RMS and rank correlation of each draw alone."""
    names = [n for n in TABLE_IV if n in scans]
    if len(names) < 4:
        return None
    splits, twin_rms, base_rms = _splits(scans)
    shift_all = fit_level_shift(scans, {n: PAPER[n].mae_db for n in names})
    mae = {n: mae_at_level(scans[n], 0.0) for n in names}
    fitted = {n: mae_at_level(scans[n], shift_all) for n in names}
    paper = [PAPER[n].mae_db for n in names]
    draws_rms, draws_rho = [], []
    for d in per_draw:
        draws_rms.append(_splits(d)[1])
        draws_rho.append(spearman([mae_at_level(d[n], 0.0) for n in names], paper))
    return HeldOutTest(tuple(splits), twin_rms, base_rms, sum(sp.twin_better for sp in splits),
                       CHAIN_LEVEL_ERROR_DB + shift_all, mae, fitted,
                       spearman([mae[n] for n in names], paper),
                       spearman([fitted[n] for n in names], paper),
                       tuple(draws_rms), tuple(draws_rho))


def held_out_from_runs(automated: dict[str, ConfigResult]) -> HeldOutTest | None:
    """The held-out test on the intra-day scans of every draw, read from their run directories."""
    per_draw: dict[int, dict[str, list[np.ndarray]]] = {}
    pooled: dict[str, list[np.ndarray]] = {}
    for name, c in automated.items():
        for r in c.runs:
            if r.get("error") or not r["label"].startswith("intra"):
                continue
            e = scan_errors(r["run_dir"])
            pooled.setdefault(name, []).append(e)
            per_draw.setdefault(r.get("draw") or 0, {}).setdefault(name, []).append(e)
    return held_out_test(pooled, [per_draw[k] for k in sorted(per_draw)])


# What sets each reproduced figure: "input" = a constant sized to a published number (it agrees
# by construction), "output" = produced by the modelled physics.
FIGURE_ROLES: dict[str, tuple[str, str]] = {
    "mae_db": ("input", "its level is the common chain level error (chain_level_error_db), sized "
               "to Tables VI-VII; only the differences between configurations are physics, and "
               "the held-out test below scores those"),
    "rmse_db": ("input", "as MAE: the common chain level sets it"),
    "median_abs_db": ("input", "dominated by the common chain level"),
    "max_abs_db": ("output", "the largest excursion of the modelled ripple (multipath, "
                   "installation scatterers, pose errors, MAX HOLD) on top of the level"),
    "pearson": ("output", "the installed-pattern ripple against the reference's spread"),
    "snr_db": ("input", "the noise floor (danl) is the median of the published floors"),
    "max_prx_dbm": ("input", "the median over the configurations is put at the published median "
                    "by the residual mixer loss; the differences between configurations are the "
                    "near-field horn's coupling (output)"),
    "peak_theta_deg": ("output", "the installed DUT beam and its ripple"),
    "repeatability_db": ("input", "the receiver stability (0.12 dB) and DUT drift (0.1 dB) sigmas "
                         "are sized to the published 0.16-0.19 dB"),
    "day_to_day_db": ("output", "the DUT re-seating and horn roll tolerances of a "
                      "re-installation on top of the intra-day noise (the bracket is fixed for "
                      "the rig: a modelling choice, a daily redraw gives several times the "
                      "published value)"),
    "lab_minutes": ("output", "planned and executed motion, settling and dwell on the twin's "
                    "clock"),
    "manual_mae_db": ("output", "the operator's placement errors (1 mm, 2 deg, 2 deg, chosen as "
                      "hand tolerances) through the near-field coupling, plus the common level"),
    "manual_reduction": ("output", "the two MAEs above; the common level enters both"),
}
ROLE_LABELS = {"mae_db": "Table VI MAE", "rmse_db": "Table VI RMSE",
               "median_abs_db": "Table VII median abs error",
               "max_abs_db": "Table VII max abs error",
               "pearson": "Table VI rho", "snr_db": "Table VI SNR",
               "max_prx_dbm": "Table VI max P_rx", "peak_theta_deg": "Table VI peak theta",
               "repeatability_db": "Table V intra-day", "day_to_day_db": "Table V day-to-day",
               "lab_minutes": "Table V scan minutes", "manual_mae_db": "manual MAE",
               "manual_reduction": "automation's MAE reduction"}
