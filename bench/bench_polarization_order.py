"""Arm motion of a dual-polarization scan in three orders of its readings, planned as ``plan``
plans (every reading from the previous goal, the scan's IK selection, planner and timing):

- back to back, alternating (the scan's order, ``scenario.grid.measurements``): each point's
  two readings in a row, the polarization order reversed from one point to the next;
- back to back, theta first at every point (one roll more per point);
- two passes: every point co-polar, then every point rolled.

Target: the scan's order below theta-first back to back, full coverage in each order; the
price of pairing a point's readings in time is its excess over two passes.

Usage: bench_polarization_order.py [SCENARIO]
"""

from __future__ import annotations

import argparse
from dataclasses import replace

from _common import SCENARIOS, write_result

from raptar_twin.campaign.dry_run import motion_time_s, plan_motions
from raptar_twin.motion.point_motion import MotionPlanner
from raptar_twin.scenario.grid import measurements, scan_points
from raptar_twin.scenario.loader import load_scenario


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("scenario", nargs="?", default="table4_8cm_20deg_dualpol")
    args = parser.parse_args()
    scenario = load_scenario(SCENARIOS / f"{args.scenario}.toml")
    pols = scenario.grid.polarizations
    assert len(pols) == 2, f"{args.scenario} measures one polarization"
    points = scan_points(scenario.grid)
    orders = {
        "back_to_back_alternating": measurements(points, pols),
        "back_to_back_theta_first": tuple(replace(p, polarization=q) for p in points for q in pols),
        "two_passes": tuple(replace(p, polarization=q) for q in pols for p in points),
    }
    rows = []
    for name, order in orders.items():
        motions = plan_motions(scenario, motion_planner=MotionPlanner(scenario, seed=0),
                               points=order)
        rows.append({"order": name, "readings": len(order),
                     "reachable": sum(m.reachable for m in motions),
                     "motion_s": round(motion_time_s(motions), 1)})
        print(f"{name:>26}: {rows[-1]['motion_s']:8.1f} s of motion, "
              f"{rows[-1]['reachable']} of {len(order)} readings reachable")
    by = {r["order"]: r["motion_s"] for r in rows}
    write_result("polarization_order", {
        "scenario": args.scenario, "rows": rows,
        "alternation_saves_s": round(by["back_to_back_theta_first"]
                                     - by["back_to_back_alternating"], 1),
        "pairing_costs_s": round(by["back_to_back_alternating"] - by["two_passes"], 1)})


if __name__ == "__main__":
    main()
