"""Adaptive dwell against the fixed 20 s dwell on the 252-point 5 cm / 10 deg scenario.

Target: the adaptive dwell's lab time <= 1/3 of the fixed 20 s dwell's, with its repeat-scan MAE
and its MAE against the reference each within 0.05 dB of the 20 s dwell's. Runs the dwell study
(fixed 1, 2, 5, 10, 20 s, the adaptive dwell with its defaults and with ``dwell_min_s`` = 3 s,
``--seeds`` noise seeds each, on Dask) and adds the MAX-HOLD physics behind the numbers: the
median bias a hold of N sweeps puts on a tone at the scan's SNRs (the only thing a longer hold
changes on the twin: the tone is steady, only the noise maximum keeps growing, as ln N).

Usage: bench_dwell.py [--seeds N] [--workers N] [--scenario NAME]
"""

from __future__ import annotations

import argparse
import time

import numpy as np
from _common import RESULTS, write_result

from raptar_twin.backends.pxa.scpi import auto_sweep_time_s
from raptar_twin.campaign.journal import JOURNAL_NAME, read_journal
from raptar_twin.rf.noise import dbm_to_mw, noise_floor_dbm, tone_plus_noise_isf
from raptar_twin.scenario.loader import load_scenario
from raptar_twin.studies.dwell import (
    ADAPTIVE,
    DwellStudyOptions,
    dwell_table_markdown,
    run_dwell_study,
    setting_label,
    write_dwell_outputs,
)

SCENARIO = "table4_5cm_10deg"
LAB_TIME_RATIO_MAX = 1.0 / 3.0
ACCURACY_TOL_DB = 0.05
HOLD_COUNT_MAX = 10_000  # :AVER:COUN limit: a hold longer than this many sweeps stops growing
ADAPTIVE_MIN_S = (3.0,)  # an adaptive floor whose hold bias is within 0.05 dB of a 10 000-sweep one


def max_hold_bias_db(snr_db: np.ndarray, sweeps: int) -> np.ndarray:
    """Median MAX-HOLD reading above the tone (dB) after ``sweeps`` sweeps at ``snr_db``
    (tone power over the mean noise power in one RBW), from rf.noise's exact distribution."""
    noise_mw = 1.0
    signal_mw = dbm_to_mw(np.asarray(snr_db, dtype=float))
    q = np.full(signal_mw.shape, -np.expm1(np.log(0.5) / sweeps))  # median of the max of N
    return 10.0 * np.log10(tone_plus_noise_isf(q, signal_mw, noise_mw) / signal_mw)


def bias_table(scenario, run_dir, dwells_s) -> dict:
    """The MAX-HOLD bias at the SNR quartiles of a run's points, per hold length."""
    acq = scenario.acquisition
    sweep_s = auto_sweep_time_s(acq.span_hz, acq.rbw_hz, acq.vbw_hz, acq.sweep_points)
    floor_dbm = noise_floor_dbm(scenario.rf.danl_dbm_per_hz, acq.rbw_hz)
    powers = np.array([r.power_dbm for r in read_journal(run_dir / JOURNAL_NAME).records if r.valid])
    snr = np.percentile(powers - floor_dbm, [5, 25, 50, 75, 95])
    rows = {}
    for dwell_s in dwells_s:
        sweeps = int(min(HOLD_COUNT_MAX, max(1, np.floor(dwell_s / sweep_s + 1e-9))))
        rows[f"{dwell_s:g} s"] = {"sweeps": sweeps,
                                  "bias_db": [round(float(b), 4) for b in max_hold_bias_db(snr, sweeps)]}
    return {"sweep_time_s": sweep_s, "snr_db_percentiles_5_25_50_75_95": [round(float(v), 2) for v in snr],
            "median_bias_by_hold": rows}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenario", default=SCENARIO)
    parser.add_argument("--seeds", type=int, default=4)
    parser.add_argument("--workers", type=int, default=2)
    args = parser.parse_args()
    scenario = load_scenario(args.scenario)
    t0 = time.perf_counter()
    import tempfile
    from pathlib import Path

    with tempfile.TemporaryDirectory(prefix="bench-dwell-") as tmp:
        result = run_dwell_study(scenario, DwellStudyOptions(
            seeds=args.seeds, workers=args.workers, adaptive_min_s=ADAPTIVE_MIN_S), out_dir=tmp)
        write_dwell_outputs(result, RESULTS / "dwell_study")
        first_20 = Path(tmp) / "runs" / f"{setting_label(20.0).replace(' ', '-')}-seed0"
        physics = bias_table(scenario, first_20, (1.0, 2.0, 5.0, 10.0, 20.0))
    wall_s = time.perf_counter() - t0
    fixed = result.row(setting_label(20.0))
    verdicts = {}
    for label in (ADAPTIVE, *(setting_label(None, m) for m in ADAPTIVE_MIN_S)):
        adaptive = result.row(label)
        ratio = adaptive.lab_s_mean / fixed.lab_s_mean
        d_repeat = adaptive.repeat_mae_db_mean - fixed.repeat_mae_db_mean
        d_mae = adaptive.mae_db_mean - fixed.mae_db_mean
        verdicts[label] = {
            "lab_time_ratio_over_fixed_20s": ratio,
            "delta_repeat_mae_db": d_repeat,
            "delta_mae_vs_reference_db": d_mae,
            "meets_lab_time": ratio <= LAB_TIME_RATIO_MAX,
            "meets_repeat_mae": abs(d_repeat) <= ACCURACY_TOL_DB,
            "meets_mae_vs_reference": abs(d_mae) <= ACCURACY_TOL_DB,
            "mae_vs_reference_not_worse": d_mae <= ACCURACY_TOL_DB,
        }
        verdicts[label]["meets_all"] = all(verdicts[label][k] for k in (
            "meets_lab_time", "meets_repeat_mae", "meets_mae_vs_reference"))
    print(dwell_table_markdown(result.rows))
    write_result("bench_dwell", {
        "scenario": scenario.name,
        "seeds": args.seeds,
        "wall_s": wall_s,
        "rows": [r.__dict__ for r in result.rows],
        "targets": {"lab_time_ratio_max": LAB_TIME_RATIO_MAX, "accuracy_tol_db": ACCURACY_TOL_DB},
        "adaptive_vs_fixed_20s": verdicts,
        "max_hold_physics": physics,
        "study_outputs": str(RESULTS / "dwell_study"),
    })


if __name__ == "__main__":
    main()
