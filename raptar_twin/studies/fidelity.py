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
* **Calibrated cells.** A calibrated profile (``calibrate``) is tied to one rig, and the four
  configurations stand on two (the riser and the table): ``profiles`` gives at most one per
  rig, and the configurations on a profile's rig run in its calibrated cell.
* **Inputs and outputs.** Each reproduced figure is labelled: an *input* is set by a constant
  sized to a published number (it agrees by construction), an *output* is produced by the
  modelled physics.

The paper's numbers are carried here (``PAPER``, ``PAPER_REPEATABILITY_DB``,
``PAPER_DAY_TO_DAY_DB``), not read at run time.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from raptar_twin.errors import ScenarioError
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
        raise ValueError("n_intra and n_days must be >= 1")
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


# --- reproduce -------------------------------------------------------------------------------------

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


@dataclass(frozen=True)
class ReproduceResult:
    automated: dict[str, ConfigResult]
    manual: dict[str, ConfigResult]
    targets: tuple[Target, ...]
    settings: dict[str, Any]
    held_out: HeldOutTest | None = None

    def to_json_dict(self) -> dict[str, Any]:
        def cr(c: ConfigResult) -> dict[str, Any]:
            d = asdict(c)
            d["runs"] = [{k: v for k, v in r.items()} for r in c.runs]
            d["per_draw"] = [{k: v for k, v in asdict(p).items() if k != "runs"}
                             for p in c.per_draw]
            return d

        held = None
        if self.held_out is not None:
            held = asdict(self.held_out) | {"beats_baseline": self.held_out.beats_baseline}
            held["splits"] = [asdict(sp) | {"twin_better": sp.twin_better}
                              for sp in self.held_out.splits]
        return {"settings": self.settings,
                "automated": {k: cr(v) for k, v in self.automated.items()},
                "manual": {k: cr(v) for k, v in self.manual.items()},
                "targets": [asdict(t) for t in self.targets],
                "held_out": held,
                "roles": {k: {"role": r, "why": w} for k, (r, w) in FIGURE_ROLES.items()},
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

    reference = load_reference_csv(Path(run_dir) / "reference.csv")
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
    def rms(x: list[float]) -> float:
        return float(np.sqrt(np.mean(np.square(x))))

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


def _held_out_from_runs(automated: dict[str, ConfigResult]) -> HeldOutTest | None:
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


def run_reproduce(out_dir: str | Path, *, scenario_dir: str | Path | None = None,
                  scenarios: Sequence[str] = TABLE_IV, n_intra: int = 3, n_days: int = 3,
                  n_manual: int = 2, n_draws: int = DEFAULT_DRAWS, seed: int = 0, day: int = 0,
                  scheduler: str | None = None, workers: int | None = None,
                  extra: dict | None = None, profiles: Sequence[str | Path] = (),
                  progress: Callable[[int, int], None] | None = None) -> ReproduceResult:
    """Run everything (one Dask batch), summarize, evaluate targets, write the report.

    ``scenario_dir``: where the Table IV scenarios are read (default: the shipped ones);
    ``n_draws``: as-built bracket draws of the automated protocol (the manual station has no
    bracket: its scans are run once); ``profiles``: calibrated profile files (``calibrate``), at
    most one per rig: the automated protocol of every configuration on a profile's rig runs in
    that calibrated cell (a calibrated bracket is not redrawn: its draws differ only in their
    noise seeds and days), the others on the nominal rig. Everything is checked before anything
    is run or written."""
    from raptar_twin.scenario.as_built import (
        load_profile_file,
        profile_overlay,
        rig_fingerprint,
    )
    from raptar_twin.scenario.loader import load_scenario

    for key, value, low in (("intra", n_intra, 1), ("days", n_days, 1), ("manual", n_manual, 1),
                            ("draws", n_draws, 1)):
        if value < low:
            raise ScenarioError("<reproduce>", key, f"must be >= {low}, got {value}")
    lab, hand = SEMI_ANECHOIC_LAB.name, MANUAL_PROBE_STATION.name
    bases = {name: load_scenario(name if scenario_dir is None
                                 else Path(scenario_dir) / f"{name}.toml") for name in scenarios}
    calibrated = match_profiles([load_profile_file(p) for p in profiles],
                                {n: rig_fingerprint(b) for n, b in bases.items()})
    profiled: dict[tuple[str, str, int | None], Scenario] = {}
    plans: list[TrialPlan] = []
    for name, base in bases.items():
        overlay = profile_overlay(calibrated[name], base) if name in calibrated else {}
        for k in range(n_draws):
            profiled[(lab, name, k)] = apply_profile(
                base, SEMI_ANECHOIC_LAB, extra=_overlaid(_with_bracket_draw(extra, k), overlay))
            plans += protocol_plans(name, lab, Path(out_dir), n_intra, n_days, seed, day, draw=k)
        profiled[(hand, name, None)] = apply_profile(base, MANUAL_PROBE_STATION, extra=extra)
        plans += protocol_plans(name, hand, Path(out_dir), n_manual, 1, seed, day)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    results = run_tasks(plan_tasks(plans, profiled), scheduler=scheduler, workers=workers,
                        progress=progress)

    def summary(name: str, prof: str, draw: int | None) -> ConfigResult:
        idx = [i for i, p in enumerate(plans)
               if p.profile == prof and p.scenario == name and p.draw == draw]
        return summarize(name, prof, [plans[i] for i in idx], [results[i] for i in idx])

    automated = {n: over_draws([summary(n, lab, k) for k in range(n_draws)]) for n in scenarios}
    manual = {n: summary(n, hand, None) for n in scenarios}
    targets = tuple(evaluate_targets(automated, manual))
    settings = {"n_intra": n_intra, "n_days": n_days, "n_manual": n_manual, "n_draws": n_draws,
                "seed": seed, "day": day, "scenarios": list(scenarios), "extra": extra or {},
                "profiles": {n: calibrated[n].path for n in scenarios if n in calibrated}}
    result = ReproduceResult(automated, manual, targets, settings, _held_out_from_runs(automated))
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


def _fs(mean: float | None, std: float | None, digits: int = 2) -> str:
    """``mean +- spread`` (the spread over the as-built draws; left out when there is none)."""
    return _f(mean, digits) if std is None or mean is None else \
        f"{_f(mean, digits)} ± {_f(std, digits)}"


def _table(header: Sequence[str], rows: Sequence[Sequence[str]]) -> str:
    lines = ["| " + " | ".join(header) + " |", "|" + "|".join("---" for _ in header) + "|"]
    lines += ["| " + " | ".join(r) + " |" for r in rows]
    return "\n".join(lines)


def tables_markdown(result: ReproduceResult) -> str:
    auto, man = result.automated, result.manual
    names = [n for n in TABLE_IV if n in auto]
    parts = []
    rows = []
    spread = {n: auto[n].metrics_std if auto[n].per_draw else {} for n in names}
    for n in names:
        a = auto[n]
        rows.append([LABELS[n], _fs(a.repeatability_db, a.repeatability_std_db),
                     f"{PAPER_REPEATABILITY_DB[0]:.2f}-"
                     f"{PAPER_REPEATABILITY_DB[1]:.2f}",
                     _f(distance_to_range(a.repeatability_db, *PAPER_REPEATABILITY_DB)
                        if a.repeatability_db is not None else None),
                     _fs(a.day_to_day_db, a.day_to_day_std_db),
                     f"{PAPER_DAY_TO_DAY_DB[0]:.2f}-{PAPER_DAY_TO_DAY_DB[1]:.2f}",
                     _f(distance_to_range(a.day_to_day_db, *PAPER_DAY_TO_DAY_DB)
                        if a.day_to_day_db is not None else None),
                     _f(a.lab_minutes, 0)])
    parts.append("## Table V: repeatability (repeat-scan MAE, dB)\n\n" + _table(
        ["config", "intra-day twin", "paper", "off range", "day-to-day twin", "paper", "off range",
         "scan min"], rows))
    rows = []
    for n in names:
        a, p = auto[n].metrics, PAPER[n]
        rows.append([LABELS[n]] + [f"{_fs(a[k], spread[n].get(k), dg)} / {_f(pv, dg)} "
                                   f"({_d(a[k], pv, dg)})" for k, pv, dg in (
            ("mae_db", p.mae_db, 2), ("rmse_db", p.rmse_db, 2), ("pearson", p.pearson, 3),
            ("snr_db", p.snr_db, 1), ("max_prx_dbm", p.max_prx_dbm, 1),
            ("peak_theta_deg", p.peak_theta_deg, 0))])
    parts.append("## Table VI: automated vs reference, twin / paper (difference)\n\n" + _table(
        ["config", "MAE dB", "RMSE dB", "rho", "SNR dB", "max P_rx dBm", "peak theta deg"], rows))
    rows = []
    for n in names:
        a, p = auto[n].metrics, PAPER[n]
        rows.append([LABELS[n], f"{_fs(a['median_abs_db'], spread[n].get('median_abs_db'))} / "
                     f"{_f(p.median_abs_db)} ({_d(a['median_abs_db'], p.median_abs_db)})",
                     f"{_fs(a['max_abs_db'], spread[n].get('max_abs_db'), 1)} / "
                     f"{_f(p.max_abs_db, 1)} ({_d(a['max_abs_db'], p.max_abs_db, 1)})"])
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
    rows = [[t.name, LABELS.get(t.config, t.config), _fs(t.twin, t.twin_std, 3), t.paper,
             "ok" if t.ok else "MISSED", f"{t.draws_ok} of {t.draws}"] for t in targets]
    text = ("## Targets\n\nThe verdict is on the mean over the as-built draws; the last column "
            "counts the draws that meet the target on their own.\n\n"
            + _table(["target", "config", "twin", "paper", "verdict", "draws passing"], rows))
    missed = {}
    for t in targets:
        if not t.ok:
            missed.setdefault(t.reason, []).append(f"{t.name} ({LABELS.get(t.config, t.config)})")
    if missed:
        text += "\n\n### Where the physics does not allow a target\n"
        for reason, which in missed.items():
            text += f"\n- **{'; '.join(which)}**: {reason}\n"
    return text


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


def roles_markdown() -> str:
    rows = [[ROLE_LABELS[k], role, why] for k, (role, why) in FIGURE_ROLES.items()]
    return ("## Inputs and outputs\n\nAn *input* is set by a constant sized to a published "
            "number, so its agreement says nothing about the physics; an *output* is produced "
            "by the modelled physics.\n\n" + _table(["figure", "role", "set by"], rows))


def _configuration_trend(held: HeldOutTest) -> str:
    names = [n for n in TABLE_IV if n in held.twin_mae_fitted_db]
    twin = [held.twin_mae_fitted_db[n] for n in names]
    paper = [PAPER[n].mae_db for n in names]
    worst_t, worst_p = names[int(np.argmax(twin))], names[int(np.argmax(paper))]
    best_t, best_p = names[int(np.argmin(twin))], names[int(np.argmin(paper))]
    return (f"At the level fitted to all four ({held.level_all_db:+.2f} dB) the twin's MAE spans "
            f"{min(twin):.2f}-{max(twin):.2f} dB over the configurations (the paper's "
            f"{min(paper):.2f}-{max(paper):.2f} dB); the twin's worst is {LABELS[worst_t]} and its "
            f"best {LABELS[best_t]}, the paper's worst {LABELS[worst_p]} and best "
            f"{LABELS[best_p]}.")


MISSING_EFFECT = (
    "What the twin lacks is a configuration-dependent error of the paper's size and order: the "
    "published MAE falls with range (4 -> 8 -> 15 cm: 1.41, 1.23, 1.19 dB) and is largest with the "
    "riser (1.58 dB), while every error mechanism the twin models either is the same for all "
    "configurations (chain level, receiver stability, drift, MAX-HOLD statistics) or is small "
    "next to the level (pose errors through a 75 deg-wide DUT beam, table multipath under "
    "absorber, the horn-board standing wave at |Gamma| 0.3). The candidates are effects that "
    "grow as the probe closes in and that the riser changes: the horn's multiple reflections "
    "with the board and fixture stronger than the modelled single re-scattering, the bracket, "
    "mixer and cable scattering that the twin's RF model does not contain at all, and the "
    "riser's own edges and mounting hardware. None of them is modelled, so the twin cannot "
    "predict which configuration measures worse.")


def _snr_shortfall(automated: dict[str, ConfigResult]) -> str:
    """The twin's SNR against the paper's: one noise floor for the lab gives some configurations
    less SNR than published, and MAX HOLD reads those higher (a larger MAE there)."""
    diffs = {n: automated[n].metrics.get("snr_db") - PAPER[n].snr_db for n in TABLE_IV
             if n in automated and automated[n].metrics.get("snr_db") is not None}
    if not diffs:
        return ""
    worst = min(diffs, key=diffs.get)
    listed = ", ".join(f"{LABELS[n]} {d:+.1f}" for n, d in diffs.items())
    return (f" The twin's SNR minus the paper's is {listed} dB: the twin has one noise floor "
            f"(the median of the published ones), so where its SNR falls short "
            f"({LABELS[worst]} most) its MAX-HOLD readings are biased higher and its MAE "
            "grows, while the paper's floors differed by 9 dB between the configurations.")


def held_out_markdown(held: HeldOutTest | None,
                      automated: dict[str, ConfigResult] | None = None) -> str:
    if held is None:
        return ""
    rows = []
    for sp in held.splits:
        rows.append([" + ".join(LABELS[n] for n in sp.fitted), f"{sp.level_db:+.2f}",
                     "; ".join(f"{LABELS[n]}: {p:.2f} / {q:.2f}" for n, p, q in
                               zip(sp.held_out, sp.predicted_mae_db, sp.paper_mae_db)),
                     f"{sp.baseline_mae_db:.2f}",
                     " / ".join(f"{e:.2f}" for e in sp.twin_error_db),
                     " / ".join(f"{e:.2f}" for e in sp.baseline_error_db),
                     "twin" if sp.twin_better else "baseline"])
    text = ("## Held-out configurations\n\nThe chain level fitted (least squares) to the published "
            "MAE of two configurations, the MAE of the other two predicted, for all six splits; "
            "the baseline predicts the mean of the two fitted configurations' published MAE. "
            "Errors of every draw's intra-day scans, re-levelled (see the module notes).\n\n"
            + _table(["fitted on", "level dB", "held out: twin / paper MAE dB", "baseline dB",
                      "twin miss dB", "baseline miss dB", "closer"], rows))
    rho = "-" if held.spearman is None else f"{held.spearman:+.2f}"
    rho_fit = "-" if held.spearman_fitted is None else f"{held.spearman_fitted:+.2f}"
    text += (f"\n\nHeld-out RMS miss: twin {held.twin_rms_db:.3f} dB, constant baseline "
             f"{held.baseline_rms_db:.3f} dB; the twin is closer in {held.splits_twin_better} of "
             f"{len(held.splits)} splits. Rank (Spearman) correlation of the configurations' MAE "
             f"with the paper's: {rho} at the profile's level ({CHAIN_LEVEL_ERROR_DB:+.2f} dB), "
             f"{rho_fit} at the level fitted to all four.")
    if held.per_draw_twin_rms_db:
        rms = np.array(held.per_draw_twin_rms_db)
        rhos = [r for r in held.per_draw_spearman if r is not None]
        text += (f" Per draw: held-out RMS miss {rms.mean():.3f} ± {rms.std():.3f} dB "
                 f"(below the baseline's in {int(np.sum(rms < held.baseline_rms_db))} of "
                 f"{rms.size} draws)")
        text += (f", rank correlation {np.mean(rhos):+.2f} ± {np.std(rhos):.2f}." if rhos else ".")
    text += "\n\n" + _configuration_trend(held)
    if held.beats_baseline:
        text += ("\n\n**The twin beats the constant baseline on held-out configurations.**")
    else:
        text += ("\n\n**The twin does not beat the constant baseline on held-out "
                 "configurations**: a constant predicts the paper's MAE of a configuration it "
                 "was not fitted to better than the twin's physics does. " + MISSING_EFFECT
                 + _snr_shortfall(automated or {}))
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


def _run_label(run: dict[str, Any]) -> str:
    return run["label"] if run.get("draw") is None else f"draw{run['draw']}/{run['label']}"


def write_reproduce_report(result: ReproduceResult, out: Path) -> None:
    from raptar_twin.files import write_json_atomic

    s = result.settings
    n_draws = s.get("n_draws", 1)
    head = (f"# raptar-twin reproduce: twin vs the paper (Tables V-VII)\n\n"
            f"Automated: `semi_anechoic_lab` on {n_draws} as-built bracket draws "
            f"(`placement.bracket_seed` 0-{n_draws - 1}), each with {s['n_intra']} intra-day "
            f"scans + {s['n_days'] - 1} further days per configuration; manual: "
            f"`manual_probe_station` (no bracket), {s['n_manual']} scans. Seeds from "
            f"{s['seed']}, day {s['day']}. A twin figure is the mean ± spread (standard "
            f"deviation) over the draws, each draw's value the mean over its intra-day scans; "
            f"the chain level error of the lab is {CHAIN_LEVEL_ERROR_DB:+.2f} dB (see the "
            f"profile).\n")
    if s.get("profiles"):
        head += ("\nCalibrated cells (`--profile`): " + "; ".join(
            f"{n} from `{path}`" for n, path in s["profiles"].items()) +
            ". Their as-built values replace the nominal rig's, and a calibrated bracket is "
            "not redrawn: its draws differ only in noise seeds and days. The other "
            "configurations run on the nominal rig. A calibrated chain level replaces the "
            "lab's, so the held-out test's level shifts are relative to each configuration's "
            "own level.\n")
    faults = [(c.profile, c.scenario, r) for store in (result.automated, result.manual)
              for c in store.values() for r in c.runs if r.get("error")]
    fault_text = ("## Faulted campaigns (left out of the means)\n\n" + "".join(
        f"- {p} / {n} / {_run_label(r)} (seed {r['seed']}, day {r['day']}): {r['error']}\n"
        for p, n, r in faults)) if faults else ""
    text = "\n\n".join([x for x in (head, tables_markdown(result), targets_markdown(result.targets),
                                      held_out_markdown(result.held_out, result.automated),
                                      roles_markdown(),
                                      fault_text, NOTES, profiles_markdown()) if x]) + "\n"
    write_json_atomic(out / "reproduce.json", result.to_json_dict())
    tmp = out / ".reproduce.md.tmp"
    tmp.write_text(text)
    tmp.replace(out / "reproduce.md")
