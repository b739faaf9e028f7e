"""``sweep`` on 1 and on 2 Dask workers: wall time, speedup and identical tables.

The same seeds on both (a task depends only on its seeds and results are ordered by (config,
sample)), so the budget rows must be equal; target: 2 workers at least 1.7x faster than 1 on a
2-core machine. The sweep is ``sweep SCENARIO --samples N`` as it ships (the ideal twin, each
of the profile's ten impairment groups alone, all together: 12 campaigns per sample) on the
72-point 8 cm scenario, one sample by default. A worker process's first campaign pays ~3 s of
imports and first-time set-up against ~2 s for each further one, a cost both worker counts pay
once, so a sweep of a handful of campaigns cannot show the scaling of a real one. This VM's
timings wander by +-10 % and more from run to run, so each worker count runs ``--repeat`` times
(alternating) and the fastest counts. On a machine other work loads, the second core is not
free and the speedup says so.

Usage: bench_workers.py [--samples N] [--repeat N] [--scenario NAME]
"""

from __future__ import annotations

import argparse
import time
from dataclasses import asdict

from _common import SCENARIOS, write_result

from raptar_twin.scenario.loader import load_scenario
from raptar_twin.studies.sweep import SweepOptions, run_sweep

TARGET_SPEEDUP = 1.7


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--samples", type=int, default=1)
    parser.add_argument("--repeat", type=int, default=2)
    parser.add_argument("--scenario", default="table4_8cm_20deg")
    args = parser.parse_args()
    scenario = load_scenario(SCENARIOS / f"{args.scenario}.toml")
    walls: dict[int, list[float]] = {1: [], 2: []}
    rows: dict[int, list] = {}
    for _ in range(args.repeat):
        for workers in (1, 2):
            t0 = time.perf_counter()
            result = run_sweep(scenario, SweepOptions(samples=args.samples, seed=0,
                                                      workers=workers))
            walls[workers].append(time.perf_counter() - t0)
            table = [asdict(r) for r in result.rows]
            if rows.setdefault(workers, table) != table:
                raise SystemExit(f"{workers} worker(s): the table changed between repeats")
    best = {k: min(v) for k, v in walls.items()}
    speedup = best[1] / best[2]
    write_result("workers", {
        "study": "sweep", "scenario": args.scenario,
        "campaigns": sum(r["samples"] + r["failed"] for r in rows[1]),
        "wall_s": {str(k): v for k, v in best.items()},
        "wall_s_all": {str(k): v for k, v in walls.items()}, "speedup_2_over_1": speedup,
        "identical_tables": rows[1] == rows[2], "target_speedup": TARGET_SPEEDUP,
        "meets_target": speedup >= TARGET_SPEEDUP and rows[1] == rows[2],
    })


if __name__ == "__main__":
    main()
