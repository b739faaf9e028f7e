"""Whole-campaign wall time on the twin.

* plan_execute: the 252-point 5 cm / 10 deg campaign planned (IK + OMPL) and executed under
  MuJoCo physics with settling, no analyzer.
* full_run: the same campaign through ``run_campaign`` — real PXA driver over TCP to the virtual
  PXA, journal with fsync per point, metrics, report. Reported three ways: ``scan_s`` (the run's
  own scan time: plan, execute, settle, acquire, journal), ``no_report_s`` (scan plus the
  metrics and exports without plots, timed by re-running ``finish_run(write_plots=False)`` on the
  finished run directory) against the target of 5 s, and ``wall_incl_report_s`` (the whole call).
* campaign_13_radii: the full published campaign (``scenarios/campaign_13_radii.toml``) the same
  way, target 25 s without the report.
Each reports the simulated lab time and the lab/wall ratio, and the CPU time of this process
(less sensitive to a loaded machine than wall time). This VM's timings wander by 10-40 % between
identical runs, even with nothing else running, so each part runs ``--repeat`` times and its
summary gives the fastest run (what the code costs; the rest is interference) beside the
slowest, and judges the target on the fastest.

Usage: bench_campaign.py [plan_execute] [full_run] [campaign_13_radii] [--repeat N]
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

from _common import SCENARIOS, write_result

from raptar_twin.backends.clock import SimClock
from raptar_twin.backends.twin import TwinRobot, TwinWorld
from raptar_twin.campaign.run import run_campaign
from raptar_twin.campaign.rundir import finish_run
from raptar_twin.motion.point_motion import MotionPlanner
from raptar_twin.scenario.grid import scan_points
from raptar_twin.scenario.loader import load_scenario

NAME = "table4_5cm_10deg"
TARGET_NO_REPORT_S = {NAME: 5.0, "campaign_13_radii": 25.0}


def plan_and_execute(scenario) -> dict:
    t0, c0 = time.perf_counter(), time.process_time()
    planner = MotionPlanner(scenario, seed=0)
    clock = SimClock()
    robot = TwinRobot(TwinWorld(scenario, day_seed=0), clock, rng=None)
    reached = steps = 0
    for point in scan_points(scenario.grid):
        motion = planner.plan_point(point, robot.joint_positions())
        if motion.reachable:
            steps += robot.execute(motion.trajectory).steps
            robot.wait_settled()
            clock.sleep(scenario.acquisition.dwell_s)
            reached += 1
    wall = time.perf_counter() - t0
    return {"points": len(scan_points(scenario.grid)), "reached": reached, "wall_s": wall,
            "cpu_s": time.process_time() - c0, "motion_steps": steps, "lab_s": clock.now_s(),
            "lab_over_wall": clock.now_s() / wall}


def full_run(scenario) -> dict:
    with tempfile.TemporaryDirectory() as tmp:
        t0, c0 = time.perf_counter(), time.process_time()
        result = run_campaign(scenario, out=Path(tmp) / "run", seed=0, rrd=False, progress=False)
        wall, cpu = time.perf_counter() - t0, time.process_time() - c0
        summary = result.summary
        t1 = time.perf_counter()
        finish_run(result.run_dir, scenario, write_plots=False)
        metrics_s = time.perf_counter() - t1
    no_report = summary["wall_s"] + metrics_s
    return {"points": summary["points"], "measured": summary["measured"],
            "scan_s": summary["wall_s"], "metrics_exports_s": metrics_s, "no_report_s": no_report,
            "wall_incl_report_s": wall, "cpu_incl_report_s": cpu,
            "lab_s": summary["estimated_lab_s"], "lab_over_wall": summary["estimated_lab_s"] / no_report,
            "mae_db": summary["mae_db"], "target_no_report_s": TARGET_NO_REPORT_S[scenario.name],
            "meets_target": no_report <= TARGET_NO_REPORT_S[scenario.name]}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("which", nargs="*", default=["plan_execute", "full_run",
                                                     "campaign_13_radii"])
    parser.add_argument("--repeat", type=int, default=1)
    args = parser.parse_args()
    scenario = load_scenario(SCENARIOS / f"{NAME}.toml")
    result: dict = {"scenario": NAME}
    for key in args.which:
        runs = []
        for _ in range(args.repeat):
            if key == "plan_execute":
                runs.append(plan_and_execute(scenario))
            elif key == "full_run":
                runs.append(full_run(scenario))
            elif key == "campaign_13_radii":
                runs.append(full_run(load_scenario(SCENARIOS / "campaign_13_radii.toml")))
            else:
                parser.error(f"unknown part {key!r}")
        result[key] = runs
        if key != "plan_execute":
            times = [r["no_report_s"] for r in runs]
            target = runs[0]["target_no_report_s"]
            result[f"{key}_summary"] = {"runs": len(times), "fastest_no_report_s": min(times),
                                        "slowest_no_report_s": max(times),
                                        "target_no_report_s": target,
                                        "meets_target": min(times) <= target}
    write_result("campaign", result)


if __name__ == "__main__":
    main()
