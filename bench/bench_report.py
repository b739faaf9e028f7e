"""What the report's figures cost: each figure's build and PNG save (150 dpi), per scenario.

The records are the twin's free-space reference at the grid's nominal poses plus 0.3 dB of
noise (no robot, no campaign): the figures' cost depends on the grid, not on where the powers
came from. Scenarios: the 8 cm (72 points) and 5 cm (252 points) Table IV grids and the
13-radius campaign (13 sets of per-radius figures).

Target: the antenna views (``cuts``, ``pattern3d``) take at most half as long as the other
figures together, so the report stays about as cheap as before them.

Usage: bench_report.py [SCENARIO ...]
"""

from __future__ import annotations

import io
import re
import sys
import time

import numpy as np
from _common import write_result

from raptar_twin.analysis.metrics import compute_scan_metrics
from raptar_twin.analysis.figure_canvas import FIGURE_DPI as _DPI
from raptar_twin.analysis.report_figures import report_figures
from raptar_twin.campaign.rundir import reference_powers
from raptar_twin.records import PointRecord
from raptar_twin.scenario.grid import scan_points
from raptar_twin.scenario.loader import load_scenario

SCENARIOS = ("table4_8cm_20deg", "table4_5cm_10deg", "campaign_13_radii")
NOISE_DB = 0.3
VIEWS = ("cuts", "pattern3d")


def records_of(scenario, seed: int = 0) -> tuple[list[PointRecord], dict[int, float]]:
    reference = reference_powers(scenario)
    rng = np.random.default_rng(seed)
    records = [PointRecord(index=p.index, phi_deg=p.phi_deg, theta_deg=p.theta_deg,
                           radius_m=p.radius_m, status="measured", valid=True,
                           power_dbm=reference[p.index] + NOISE_DB * rng.standard_normal(),
                           dwell_s=20.0, motion_s=3.0, settle_s=0.5, acquire_s=0.2,
                           planner="direct", planning_ms=1.0, noise_floor_dbm=-70.0)
               for p in scan_points(scenario.grid)]
    return records, reference


def bench(name: str) -> dict:
    scenario = load_scenario(name)
    records, reference = records_of(scenario)
    metrics = compute_scan_metrics(records, reference)
    t0 = time.perf_counter()
    figures = report_figures(records, reference, metrics)
    build_s = time.perf_counter() - t0
    save_s: dict[str, float] = {}
    for stem, fig in figures.items():
        t = time.perf_counter()
        fig.savefig(io.BytesIO(), format="png", dpi=_DPI)
        kind = re.sub(r"_r[\d.]+mm$", "", stem)  # per radius: summed over the radii
        save_s[kind] = save_s.get(kind, 0.0) + time.perf_counter() - t
    views = sum(v for k, v in save_s.items() if k in VIEWS)
    others = sum(v for k, v in save_s.items() if k not in VIEWS)
    return {"scenario": name, "points": len(records), "figures": len(figures),
            "build_s": round(build_s, 3), "save_s": {k: round(v, 3) for k, v in save_s.items()},
            "views_save_s": round(views, 3), "other_save_s": round(others, 3),
            "views_over_others": round(views / others, 3),
            "target_met": views <= 0.5 * others}


def main(names) -> None:
    rows = [bench(name) for name in names]
    for r in rows:
        print(f"{r['scenario']}: {r['figures']} figures, build {r['build_s']:.2f} s, views "
              f"{r['views_save_s']:.2f} s vs others {r['other_save_s']:.2f} s "
              f"({r['views_over_others']:.2f}); target {'met' if r['target_met'] else 'MISSED'}")
    write_result("report_figures", {"dpi": _DPI, "noise_db": NOISE_DB, "runs": rows})


if __name__ == "__main__":
    main(sys.argv[1:] or SCENARIOS)
