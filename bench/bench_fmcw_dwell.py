"""Dwell on the DUT as the FMCW radar it is: the BGT60TR13C preset scenario.

Runs the dwell study on ``table4_8cm_20deg_bgt60tr13c`` (fixed 1, 5, 20, 60 s and the adaptive
dwell, which under an FMCW DUT waits for the band's MAX-HOLD trace), then the adaptive dwell
with the tone's rule (``dwell_converged_on = "peak"``), and compares every run's readings with
the same seed's fixed 60 s run point by point: a dwell that stops before the band has filled
reads low, which the MAE against the CW reference does not show (docs/physics.md).

Usage: bench_fmcw_dwell.py [--seeds N] [--workers N]
"""

from __future__ import annotations

import argparse
import tempfile
import time
import tomllib
from pathlib import Path

import numpy as np
from _common import RESULTS, SCENARIOS, write_result

from raptar_twin.campaign.journal import JOURNAL_NAME, read_journal
from raptar_twin.scenario.loader import load_scenario
from raptar_twin.scenario.impairments import dump_toml
from raptar_twin.scenario.spec import parse_scenario
from raptar_twin.studies.dwell import (
    DwellStudyOptions,
    dwell_table_markdown,
    run_dwell_study,
    write_dwell_outputs,
)

SCENARIO = "table4_8cm_20deg_bgt60tr13c"
DWELLS_S = (1.0, 5.0, 20.0, 60.0)


def _powers(run_dir: Path) -> dict[int, float]:
    return {r.index: r.power_dbm for r in read_journal(run_dir / JOURNAL_NAME).records if r.valid}


def against_long_dwell(runs: Path, long_runs: Path, seeds: int) -> dict:
    """Per run directory: mean and mean-absolute difference (dB) and the lowest point against
    the same seed's fixed 60 s run."""
    out = {}
    for d in sorted(p for p in runs.iterdir() if p.is_dir()):
        seed = int(d.name.rsplit("seed", 1)[1])
        if seed >= seeds:
            continue
        ref = _powers(long_runs / f"fixed-60-s-seed{seed}")
        mine = _powers(d)
        diff = np.array([mine[k] - ref[k] for k in sorted(set(mine) & set(ref))])
        out[d.name] = {"mean_db": float(diff.mean()), "mae_db": float(np.abs(diff).mean()),
                       "min_db": float(diff.min())}
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=2)
    parser.add_argument("--workers", type=int, default=2)
    args = parser.parse_args()
    scenario = load_scenario(SCENARIOS / f"{SCENARIO}.toml")
    data = tomllib.loads(scenario.text)
    data["acquisition"] = {**data["acquisition"], "dwell": "adaptive", "dwell_converged_on": "peak"}
    tone_rule = parse_scenario(dump_toml(data), scenario.source)
    t0 = time.perf_counter()
    with tempfile.TemporaryDirectory(prefix="bench-fmcw-dwell-") as tmp:
        band, peak = Path(tmp) / "band", Path(tmp) / "peak"
        result = run_dwell_study(scenario, DwellStudyOptions(
            dwells_s=DWELLS_S, seeds=args.seeds, workers=args.workers), out_dir=band)
        tone = run_dwell_study(tone_rule, DwellStudyOptions(
            dwells_s=(), seeds=args.seeds, workers=args.workers), out_dir=peak)
        write_dwell_outputs(result, RESULTS / "fmcw_dwell_study")
        versus = against_long_dwell(band / "runs", band / "runs", args.seeds)
        versus.update({f"tone-rule-{k}": v for k, v in
                       against_long_dwell(peak / "runs", band / "runs", args.seeds).items()})
    print(dwell_table_markdown(result.rows))
    print("tone's rule:", dwell_table_markdown(tone.rows).splitlines()[-1])
    for name, v in versus.items():
        print(f"{name}: {v['mean_db']:+.3f} dB mean, {v['mae_db']:.3f} dB MAE vs 60 s")
    write_result("bench_fmcw_dwell", {
        "scenario": SCENARIO, "seeds": args.seeds, "wall_s": time.perf_counter() - t0,
        "rows": [r.__dict__ for r in result.rows],
        "tone_rule_rows": [r.__dict__ for r in tone.rows],
        "against_fixed_60s": versus,
    })


if __name__ == "__main__":
    main()
