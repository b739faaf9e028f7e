"""Whole-campaign wall time on the twin.

* plan+execute: the 252-point 5 cm / 10 deg campaign planned (IK + OMPL) and executed under MuJoCo
  physics with settling, no analyzer: target <= 60 s wall.
* full run: the same campaign through ``raptar-twin run`` machinery — real PXA driver over TCP to
  the virtual PXA, journal with fsync per point, metrics, report: target <= 90 s wall.
Both report the simulated lab time and the lab/wall ratio.
"""

from __future__ import annotations

import sys
import tempfile
import time
from pathlib import Path

from _common import SCENARIOS, write_result

from raptar_twin.backends.clock import SimClock
from raptar_twin.backends.twin import TwinRobot, TwinWorld
from raptar_twin.campaign.run import run_campaign
from raptar_twin.motion.planner import MotionPlanner
from raptar_twin.scenario.grid import scan_points
from raptar_twin.scenario.spec import load_scenario

NAME = "table4_5cm_10deg"


def plan_and_execute(scenario) -> dict:
    t0 = time.perf_counter()
    planner = MotionPlanner(scenario, seed=0)
    clock = SimClock()
    robot = TwinRobot(TwinWorld(scenario, day_seed=0), clock, rng=None)
    reached = 0
    for point in scan_points(scenario.grid):
        motion = planner.plan_point(point, robot.joint_positions())
        if motion.reachable:
            robot.execute(motion.trajectory)
            robot.wait_settled()
            clock.sleep(scenario.acquisition.dwell_s)
            reached += 1
    wall = time.perf_counter() - t0
    return {"points": len(scan_points(scenario.grid)), "reached": reached, "wall_s": wall,
            "lab_s": clock.now_s(), "lab_over_wall": clock.now_s() / wall, "target_wall_s": 60}


def full_run(scenario) -> dict:
    with tempfile.TemporaryDirectory() as tmp:
        summary = run_campaign(scenario, out=Path(tmp) / "run", seed=0, rrd=False,
                               progress=False).summary
    return {"points": summary["points"], "measured": summary["measured"],
            "wall_s": summary["wall_s"], "lab_s": summary["estimated_lab_s"],
            "lab_over_wall": summary["estimated_lab_s"] / summary["wall_s"],
            "mae_db": summary["mae_db"], "target_wall_s": 90}


def main() -> None:
    scenario = load_scenario(SCENARIOS / f"{NAME}.toml")
    which = sys.argv[1:] or ["plan_execute", "full_run"]
    result = {"scenario": NAME}
    if "plan_execute" in which:
        result["plan_execute"] = plan_and_execute(scenario)
    if "full_run" in which:
        t0 = time.perf_counter()
        result["full_run"] = full_run(scenario)
        result["full_run"]["wall_incl_report_s"] = time.perf_counter() - t0
    write_result("campaign", result)


if __name__ == "__main__":
    main()
