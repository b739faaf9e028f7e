"""Collision checks per second and IK candidate set + filters per pose.

Collision (``CollisionChecker.is_free``, one call per configuration, Python overhead included,
single thread), on each Table IV scene:

* near home: home +- 0.3 rad per joint (where the scan works), 100,000 configurations, target
  >= 50,000 checks/s;
* uniform: 10,000 configurations uniform over the Panda's whole joint range, in the riser scene,
  without the clearance margin (contact only, target >= 100,000/s) and with the scenario's
  ``ik.min_clearance_m`` (target >= 50,000/s). The checker's wrist map (``cell.wrist_map``) is
  filled as checks land in its cells: the first pass, on a scene of its own, starts from an
  empty map and is reported apart; the repeated passes share the map, as a campaign's checks
  do, and give the figures against the targets. The time to fill the whole map is reported too.

IK candidates + filters per pose: median <= 2 ms over the Table IV points in scan order.

Usage: bench_collision_ik.py [--repeat N]
"""

from __future__ import annotations

import argparse
import time

import numpy as np
from _common import SCENARIOS, TABLE_IV, write_result

from raptar_twin.arm import get_profile
from raptar_twin.cell.collision import CollisionChecker
from raptar_twin.cell.scene import Scene, nominal_scene, scene_config
from raptar_twin.cell.wrist_map import BLOCKED, FREE, UNSURE, wrist_map
from raptar_twin.motion.ik import IKSolver
from raptar_twin.scenario.grid import nominal_probe_poses
from raptar_twin.scenario.loader import load_scenario

UNIFORM_TARGET_PER_S = {"no_margin": 100_000, "margin": 50_000}
VERDICTS = (("free", FREE), ("blocked", BLOCKED), ("unsure", UNSURE))


def _time_is_free(checker, qs) -> dict:
    is_free = checker.is_free
    t0 = time.perf_counter()
    free = sum(is_free(q) for q in qs)
    dt = time.perf_counter() - t0
    return {"checks": len(qs), "seconds": dt, "checks_per_s": len(qs) / dt,
            "free_fraction": free / len(qs)}


def bench_collision(scenario, n: int = 100_000) -> dict:
    checker = CollisionChecker(nominal_scene(scenario.rig), scenario.ik.min_clearance_m)
    prof = get_profile("panda")
    rng = np.random.default_rng(0)
    # Configurations near the scan (home +- 0.3 rad), where the checker is used.
    qs = np.clip(np.array(scenario.robot.home_q_rad) + rng.uniform(-0.3, 0.3, (n, 7)),
                 prof.q_min_rad, prof.q_max_rad)
    return _time_is_free(checker, qs)


def bench_collision_uniform(scenario, n: int = 10_000) -> dict:
    """Uniform over the whole joint range: most of these are far from the scan, many collide."""
    scene = nominal_scene(scenario.rig)
    prof = get_profile(scenario.robot.profile)
    qs = np.random.default_rng(0).uniform(prof.q_min_rad, prof.q_max_rad, (n, 7))
    out = {}
    for key, clearance in (("no_margin", 0.0), ("margin", scenario.ik.min_clearance_m)):
        out[key] = {"min_clearance_m": clearance, **_time_is_free(
            CollisionChecker(scene, clearance), qs), "target_per_s": UNIFORM_TARGET_PER_S[key]}
    return out


def bench_wrist_map_fill(scenario) -> dict:
    """The one-off cost of the checker's wrist map over the whole (q6, q7) range, on a scene
    of its own (each coarse cell is otherwise filled when a check first lands in it)."""
    out = {}
    for key, clearance in (("no_margin", 0.0), ("margin", scenario.ik.min_clearance_m)):
        wrist = wrist_map(CollisionChecker(Scene(scene_config(scenario.rig)), clearance))
        t0 = time.perf_counter()
        wrist.fill_all()
        out[key] = {"seconds": time.perf_counter() - t0,
                    "link5_cells": {name: wrist.link5.fraction(code) for name, code in VERDICTS},
                    "tool_link6_cells": {name: wrist.tool_link6.fraction(code)
                                         for name, code in VERDICTS}}
    return out


def bench_ik(scenario) -> dict:
    scene = nominal_scene(scenario.rig)
    checker = CollisionChecker(scene, scenario.ik.min_clearance_m)
    solver = IKSolver(checker, get_profile(scenario.robot.profile), scenario.ik,
                      home_q_rad=scenario.robot.home_q_rad)
    q = np.array(scenario.robot.home_q_rad)
    times, candidates, admissible = [], [], 0
    for T in nominal_probe_poses(scenario):
        t0 = time.perf_counter()
        res = solver.solve(T, q)
        times.append(time.perf_counter() - t0)
        candidates.append(res.n_candidates)
        if res.best is not None:
            admissible += 1
            q = np.array(res.best.q_rad)
    ms = np.array(times) * 1e3
    return {"poses": len(ms), "admissible": admissible, "median_ms": float(np.median(ms)),
            "p95_ms": float(np.percentile(ms, 95)), "max_ms": float(ms.max()),
            "candidates_median": float(np.median(candidates))}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=5,
                        help="repeat the uniform pass (a noisy machine: each is kept, the fastest "
                             "and slowest summarized)")
    args = parser.parse_args()
    scenarios = [load_scenario(SCENARIOS / f"{n}.toml") for n in TABLE_IV]
    riser = [s for s in scenarios if s.rig.riser]
    # The first uniform pass starts with the scene's wrist maps empty (their cells are filled as
    # the checks land in them); the later ones share the filled maps, as a campaign's checks do.
    first = {s.name: bench_collision_uniform(s) for s in riser}
    collision = {s.name: bench_collision(s) for s in scenarios}
    uniform = [{s.name: bench_collision_uniform(s) for s in riser} for _ in range(args.repeat)]
    wrist_fill = {s.name: bench_wrist_map_fill(s) for s in riser}
    ik = {s.name: bench_ik(s) for s in scenarios}
    all_ik_ms = [v["median_ms"] for v in ik.values()]
    write_result("collision_ik", {
        "collision": collision,
        "collision_checks_per_s_min": min(v["checks_per_s"] for v in collision.values()),
        "collision_target_per_s": 50_000,
        "collision_uniform_first_pass_empty_wrist_map": first,
        "wrist_map_fill_all": wrist_fill,
        "collision_uniform_riser_scene": uniform,
        # Per margin setting over the riser scenes and the passes after the first: the fastest
        # pass (what the code costs on this VM, whose timings wander by 10-40 %) and the slowest.
        "collision_uniform_per_s_best": {
            key: min(max(p[name][key]["checks_per_s"] for p in uniform) for name in uniform[0])
            for key in UNIFORM_TARGET_PER_S},
        "collision_uniform_per_s_worst": {
            key: min(p[name][key]["checks_per_s"] for p in uniform for name in p)
            for key in UNIFORM_TARGET_PER_S},
        "collision_uniform_target_per_s": UNIFORM_TARGET_PER_S,
        "ik": ik,
        "ik_median_ms_worst_scenario": max(all_ik_ms),
        "ik_target_median_ms": 2.0,
    })


if __name__ == "__main__":
    main()
