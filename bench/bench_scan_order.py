"""Estimated motion time of ``[grid] order = "optimized"`` against serpentine, per Table IV
scenario: the ``plan`` figures (``motion_s``, ``serpentine_motion_s``), i.e. every point planned
from the previous goal in the visiting order with the scan's own IK selection, planner and time
parameterization. Also the wall time the tour takes to compute (paid once per run, lazily).

Target: optimized < serpentine on every scenario, full coverage in both orders.

Usage: bench_scan_order.py [SCENARIO ...]
"""

from __future__ import annotations

import argparse
import time

from _common import SCENARIOS, TABLE_IV, write_result

from raptar_twin.campaign.dry_run import plan
from raptar_twin.campaign.order import visiting_order
from raptar_twin.scenario.loader import load_scenario
from raptar_twin.scenario.spec import Scenario, parse_scenario


def optimized_variant(scenario: Scenario) -> Scenario:
    """The shipped scenario with ``order = "optimized"`` (the text too, so its hash differs)."""
    line = 'order = "serpentine"'
    assert scenario.text.count(line) == 1, scenario.source
    return parse_scenario(scenario.text.replace(line, 'order = "optimized"'), scenario.source)


def bench_scenario(name: str) -> dict:
    scenario = optimized_variant(load_scenario(SCENARIOS / f"{name}.toml"))
    t0 = time.perf_counter()
    visiting_order(scenario)
    tour_s = time.perf_counter() - t0
    summary = plan(scenario)
    optimized, serpentine = summary["motion_s"], summary["serpentine_motion_s"]
    return {"scenario": name, "points": summary["points"], "coverage": summary["coverage"],
            "home_fallbacks": summary["home_fallbacks"],
            "serpentine_motion_s": round(serpentine, 3), "optimized_motion_s": round(optimized, 3),
            "cut_s": round(serpentine - optimized, 3),
            "cut_fraction": round(1.0 - optimized / serpentine, 4),
            "estimated_lab_s": round(summary["estimated_lab_s"], 1),
            "tour_wall_s": round(tour_s, 2), "optimized_is_shorter": optimized < serpentine}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("scenarios", nargs="*", default=list(TABLE_IV))
    args = parser.parse_args()
    rows = [bench_scenario(name) for name in args.scenarios]
    for r in rows:
        print(f"{r['scenario']:>20}: serpentine {r['serpentine_motion_s']:8.1f} s -> optimized "
              f"{r['optimized_motion_s']:8.1f} s ({100 * r['cut_fraction']:5.1f} % less), "
              f"coverage {r['coverage']:.2f}, tour {r['tour_wall_s']:.1f} s")
    write_result("scan_order", {"rows": rows,
                                "all_shorter": all(r["optimized_is_shorter"] for r in rows)})


if __name__ == "__main__":
    main()
