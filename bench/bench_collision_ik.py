"""Collision checks per second and IK candidate set + filters per pose.

Targets: >= 50,000 collision checks/s single thread (Python overhead included) on the Table IV
scene; IK candidates + filters per pose median <= 2 ms over the Table IV points in scan order.
"""

from __future__ import annotations

import time

import numpy as np
from _common import SCENARIOS, TABLE_IV, write_result

from raptar_twin.arm import get_profile
from raptar_twin.cell.collision import CollisionChecker
from raptar_twin.cell.scene import nominal_scene
from raptar_twin.motion.ik import IKSolver
from raptar_twin.scenario.grid import nominal_probe_poses
from raptar_twin.scenario.spec import load_scenario


def bench_collision(scenario, n: int = 100_000) -> dict:
    checker = CollisionChecker(nominal_scene(scenario.rig), scenario.ik.min_clearance_m)
    prof = get_profile("panda")
    rng = np.random.default_rng(0)
    # Configurations near the scan (home +- 0.3 rad), where the checker is used.
    qs = np.clip(np.array(scenario.robot.home_q_rad) + rng.uniform(-0.3, 0.3, (n, 7)),
                 prof.q_min_rad, prof.q_max_rad)
    is_free = checker.is_free
    t0 = time.perf_counter()
    free = sum(is_free(q) for q in qs)
    dt = time.perf_counter() - t0
    return {"checks": n, "seconds": dt, "checks_per_s": n / dt, "free_fraction": free / n}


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
    scenarios = [load_scenario(SCENARIOS / f"{n}.toml") for n in TABLE_IV]
    collision = {s.name: bench_collision(s) for s in scenarios}
    ik = {s.name: bench_ik(s) for s in scenarios}
    all_ik_ms = [v["median_ms"] for v in ik.values()]
    write_result("collision_ik", {
        "collision": collision,
        "collision_checks_per_s_min": min(v["checks_per_s"] for v in collision.values()),
        "collision_target_per_s": 50_000,
        "ik": ik,
        "ik_median_ms_worst_scenario": max(all_ik_ms),
        "ik_target_median_ms": 2.0,
    })


if __name__ == "__main__":
    main()
