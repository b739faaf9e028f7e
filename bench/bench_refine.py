"""Adaptive angular refinement against uniform grids, on a twin DUT with a narrow null.

The DUT is the built-in pattern with a Gaussian null (30 dB deep, 5 deg wide) between the 20 deg
grid lines of the 8 cm Table IV grid (72 points). The refined scan adds 30 % (22 points,
``[grid.refine] budget_points``); the measurement is the twin's free-space reference, so the
numbers are the sampling alone, not noise. Each scan is interpolated (the refinement's cubic RBF)
to a dense 2.5 deg twin reference and compared there; the uniform grids have about as many points
(90 and 96). A few other null positions and widths show how much the gain depends on where the
feature falls.

Target: the refined scan's RMS interpolation error below every uniform grid's.

Usage: bench_refine.py
"""

from __future__ import annotations

import tempfile
import time
from pathlib import Path

import numpy as np
from _common import write_result

from raptar_twin.campaign.refine import interpolation_error_db, refine_offline
from raptar_twin.cell.scene import nominal_scene
from raptar_twin.rf import build_rf_model
from raptar_twin.rf.config import RfConfig
from raptar_twin.rf.pattern_io import write_pattern_csv
from raptar_twin.rf.patterns import DutPattern, with_null
from raptar_twin.rf.reference import free_space_reference
from raptar_twin.scenario.grid import nominal_probe_poses, scan_points
from raptar_twin.scenario.spec import parse_scenario

BASE = (20.0, [0, 20, 40, 60])
UNIFORM = ((15.0, [0, 20, 40, 60]), (20.0, [0, 15, 30, 45, 60]))
BUDGET = 22
NULLS = ((32.0, 50.0, 5.0), (48.0, 130.0, 5.0), (25.0, 250.0, 5.0), (32.0, 50.0, 4.0))
POLE_OFFSET_DEG = 10.0


def scenario(folder: Path, dphi, thetas, refine=""):
    return parse_scenario(f"""name = "null_dut"
[grid]
[[grid.shells]]
radius_m = 0.08
dphi_deg = {dphi}
theta_deg = {list(thetas)}
{refine}
[rf]
dut_pattern_file = "null.csv"
""", str(folder / "null_dut.toml"))


def measure(s):
    model = build_rf_model(s.rf, base_dir=s.base_dir)
    dut = nominal_scene(s.rig).dut_pose()
    return lambda points: free_space_reference(model, points, dut, nominal_probe_poses(s, points))


def bench_null(theta, phi, width) -> dict:
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        write_pattern_csv(folder / "null.csv",
                          with_null(DutPattern.from_config(RfConfig()), theta, phi, 30.0, width))
        dense = scenario(folder, 2.5, [float(t) for t in np.arange(0, 60.01, 2.5)])
        truth = scan_points(dense.grid)
        truth_db = measure(dense)(truth)
        refined_s = scenario(folder, *BASE, f"[grid.refine]\nbudget_points = {BUDGET}\n"
                             "target_db = 0.05\n")
        t0 = time.perf_counter()
        points, values = refine_offline(refined_s.grid, measure(refined_s))
        select_s = time.perf_counter() - t0
        base = scan_points(refined_s.grid)
        row = {"null_theta_deg": theta, "null_phi_deg": phi, "null_width_deg": width,
               "base_points": len(base), "refined_points": len(points),
               "select_wall_s": round(select_s, 2),
               "added": [[p.phi_deg, p.theta_deg] for p in points[len(base):]]}
        rms, worst = interpolation_error_db(base, values[:len(base)], truth, truth_db,
                                            POLE_OFFSET_DEG)
        row["base_rms_db"], row["base_max_db"] = round(rms, 3), round(worst, 2)
        rms, worst = interpolation_error_db(points, values, truth, truth_db, POLE_OFFSET_DEG)
        row["refined_rms_db"], row["refined_max_db"] = round(rms, 3), round(worst, 2)
        row["uniform"] = []
        for dphi, thetas in UNIFORM:
            s = scenario(folder, dphi, thetas)
            grid = scan_points(s.grid)
            rms, worst = interpolation_error_db(grid, measure(s)(grid), truth, truth_db,
                                                POLE_OFFSET_DEG)
            row["uniform"].append({"dphi_deg": dphi, "theta_deg": thetas, "points": len(grid),
                                   "rms_db": round(rms, 3), "max_db": round(worst, 2)})
        row["refined_beats_all_uniform"] = all(row["refined_rms_db"] < u["rms_db"]
                                               for u in row["uniform"])
    return row


def main() -> None:
    rows = [bench_null(*null) for null in NULLS]
    for r in rows:
        uniform = ", ".join(f"{u['points']} pts {u['rms_db']:.2f}" for u in r["uniform"])
        print(f"null ({r['null_theta_deg']:g}, {r['null_phi_deg']:g}) w {r['null_width_deg']:g}"
              f": base {r['base_points']} pts {r['base_rms_db']:.2f} dB, refined "
              f"{r['refined_points']} pts {r['refined_rms_db']:.2f} dB, uniform {uniform} dB "
              f"RMS vs the 2.5 deg reference")
    write_result("refine", {"rows": rows, "headline": rows[0]})


if __name__ == "__main__":
    main()
