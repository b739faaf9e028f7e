"""Suggest ``[expect]`` regression bands for scenarios from runs over noise seeds (Dask).

    python tools/suggest_bands.py SCENARIO... [--seeds N] [--workers N] [--json FILE]

Runs every scenario on the twin (day 0) for seeds 0..N-1 and prints, per scenario, the TOML
lines of the two-sided bands (raptar_twin.studies.bands.suggest_bands) and the seeds' values.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from raptar_twin.scenario.spec import load_scenario
from raptar_twin.studies.bands import BAND_METRICS, suggest_bands
from raptar_twin.studies.sweep import CampaignTask, run_tasks


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("scenarios", nargs="+")
    parser.add_argument("--seeds", type=int, default=5)
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--json", default=None, help="write every seed's summary here")
    args = parser.parse_args(argv)
    scenarios = [load_scenario(s) for s in args.scenarios]
    tasks = [CampaignTask((s.name, seed), s.text, s.source, seed, 0)
             for s in scenarios for seed in range(args.seeds)]
    results = run_tasks(tasks, workers=args.workers)
    report = {}
    for s in scenarios:
        runs = [r for r in results if r["key"][0] == s.name]
        failed = [r["error"] for r in runs if r["error"]]
        if failed:
            print(f"{s.name}: {len(failed)} seed(s) faulted: {failed[0]}", file=sys.stderr)
        bands = suggest_bands([r for r in runs if not r["error"]])
        report[s.name] = {"bands": bands, "runs": runs}
        print(f"# {s.name}: {len(runs)} seeds")
        for metric in BAND_METRICS:
            if metric in bands:
                values = ", ".join(f"{r[metric]:.4g}" for r in runs if r.get(metric) is not None)
                print(f"{metric} = [{bands[metric][0]}, {bands[metric][1]}]  # {values}")
    if args.json:
        Path(args.json).write_text(json.dumps(report, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
