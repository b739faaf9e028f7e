"""The ``reproduce`` report: Tables V-VII twin against paper, the targets, the held-out test,
which figures are inputs and which outputs, and the profiles (``reproduce.md``)."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from raptar_twin.files import write_json_atomic, write_text_atomic
from raptar_twin.scenario.impairments import (
    CHAIN_LEVEL_ERROR_DB,
    MANUAL_PROBE_STATION,
    SEMI_ANECHOIC_LAB,
)
from raptar_twin.studies.fidelity import (
    FIGURE_ROLES,
    LABELS,
    PAPER,
    PAPER_DAY_TO_DAY_DB,
    PAPER_REPEATABILITY_DB,
    ROLE_LABELS,
    TABLE_IV,
    ConfigResult,
    HeldOutTest,
    Target,
    distance_to_range,
    manual_reduction_percent,
)
from raptar_twin.studies.number_format import fixed, signed_difference, with_spread
from raptar_twin.studies.reproduce_result import ReproduceResult

REPRODUCE_MD, REPRODUCE_JSON = "reproduce.md", "reproduce.json"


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
        rows.append([LABELS[n], with_spread(a.repeatability_db, a.repeatability_std_db),
                     f"{PAPER_REPEATABILITY_DB[0]:.2f}-"
                     f"{PAPER_REPEATABILITY_DB[1]:.2f}",
                     fixed(distance_to_range(a.repeatability_db, *PAPER_REPEATABILITY_DB)
                        if a.repeatability_db is not None else None),
                     with_spread(a.day_to_day_db, a.day_to_day_std_db),
                     f"{PAPER_DAY_TO_DAY_DB[0]:.2f}-{PAPER_DAY_TO_DAY_DB[1]:.2f}",
                     fixed(distance_to_range(a.day_to_day_db, *PAPER_DAY_TO_DAY_DB)
                        if a.day_to_day_db is not None else None),
                     fixed(a.lab_minutes, 0)])
    parts.append("## Table V: repeatability (repeat-scan MAE, dB)\n\n" + _table(
        ["config", "intra-day twin", "paper", "off range", "day-to-day twin", "paper", "off range",
         "scan min"], rows))
    rows = []
    for n in names:
        a, p = auto[n].metrics, PAPER[n]
        rows.append([LABELS[n]] + [f"{with_spread(a[k], spread[n].get(k), dg)} / {fixed(pv, dg)} "
                                   f"({signed_difference(a[k], pv, dg)})" for k, pv, dg in (
            ("mae_db", p.mae_db, 2), ("rmse_db", p.rmse_db, 2), ("pearson", p.pearson, 3),
            ("snr_db", p.snr_db, 1), ("max_prx_dbm", p.max_prx_dbm, 1),
            ("peak_theta_deg", p.peak_theta_deg, 0))])
    parts.append("## Table VI: automated vs reference, twin / paper (difference)\n\n" + _table(
        ["config", "MAE dB", "RMSE dB", "rho", "SNR dB", "max P_rx dBm", "peak theta deg"], rows))
    rows = []
    for n in names:
        a, p = auto[n].metrics, PAPER[n]
        median, largest = a["median_abs_db"], a["max_abs_db"]
        rows.append([LABELS[n], f"{with_spread(median, spread[n].get('median_abs_db'))} / "
                     f"{fixed(p.median_abs_db)} ({signed_difference(median, p.median_abs_db)})",
                     f"{with_spread(largest, spread[n].get('max_abs_db'), 1)} / "
                     f"{fixed(p.max_abs_db, 1)} ({signed_difference(largest, p.max_abs_db, 1)})"])
    parts.append("## Table VII: |error| distribution, twin / paper (difference)\n\n" + _table(
        ["config", "median |e| dB", "max |e| dB"], rows))
    rows = []
    for n in names:
        if n not in man:
            continue
        am, mm = auto[n].metrics.get("mae_db"), man[n].metrics.get("mae_db")
        red_t = manual_reduction_percent(am, mm)
        red_p = manual_reduction_percent(PAPER[n].mae_db, PAPER[n].manual_mae_db)
        paper_mm = PAPER[n].manual_mae_db
        rows.append([LABELS[n],
                     f"{fixed(mm)} / {fixed(paper_mm)} ({signed_difference(mm, paper_mm)})",
                     f"{fixed(red_t, 1)} / {fixed(red_p, 1)} "
                     f"({signed_difference(red_t, red_p, 1)})",
                     fixed(man[n].metrics.get("pearson"), 3)])
    parts.append("## Manual baseline (manual_probe_station), twin / paper (difference)\n\n" + _table(
        ["config", "manual MAE dB", "automation's MAE reduction %", "manual rho"], rows))
    return "\n\n".join(parts)


def targets_markdown(targets: Sequence[Target]) -> str:
    rows = [[t.name, LABELS.get(t.config, t.config), with_spread(t.twin, t.twin_std, 3), t.paper,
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
    """``reproduce.md`` (every section above) and ``reproduce.json`` in ``out``."""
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
    write_json_atomic(out / REPRODUCE_JSON, result.to_json_dict())
    write_text_atomic(out / REPRODUCE_MD, text)
