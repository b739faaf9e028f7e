"""``sweep`` on 1 and on 2 Dask workers: wall time, speedup and identical tables.

The same seeds on both (a task depends only on its seeds and results are ordered by (config,
sample)), so the budget rows must be equal; target: 2 workers at least 1.7x faster than 1 on a
2-core machine. The sweep is kept small (the ideal twin and all groups together, ``--samples``
each, on the 72-point 8 cm scenario) so it finishes in minutes; on a machine other work loads,
the second core is not free and the speedup says so.

Usage: bench_workers.py [--samples N] [--scenario NAME]
"""

from __future__ import annotations

import argparse
import time
from dataclasses import asdict

from _common import SCENARIOS, write_result

from raptar_twin.scenario.spec import load_scenario
from raptar_twin.studies.sweep import run_sweep

TARGET_SPEEDUP = 1.7


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--samples", type=int, default=2)
    parser.add_argument("--scenario", default="table4_8cm_20deg")
    args = parser.parse_args()
    scenario = load_scenario(SCENARIOS / f"{args.scenario}.toml")
    runs, rows = {}, {}
    for workers in (1, 2):
        t0 = time.perf_counter()
        result = run_sweep(scenario, samples=args.samples, seed=0, groups=[], workers=workers)
        runs[workers] = time.perf_counter() - t0
        rows[workers] = [asdict(r) for r in result.rows]
    speedup = runs[1] / runs[2]
    write_result("workers", {
        "study": "sweep", "scenario": args.scenario, "campaigns": 2 * args.samples,
        "wall_s": {str(k): v for k, v in runs.items()}, "speedup_2_over_1": speedup,
        "identical_tables": rows[1] == rows[2], "target_speedup": TARGET_SPEEDUP,
        "meets_target": speedup >= TARGET_SPEEDUP and rows[1] == rows[2],
    })


if __name__ == "__main__":
    main()
