"""Cold start of the CLI: ``validate`` of a shipped scenario, ``plan --help`` and ``report`` of a
finished run, each a fresh process (median of N runs, wall time). Target: validate < 1 s.

    python bench/bench_cold_start.py [N]
"""

from __future__ import annotations

import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from _common import write_result

SCENARIO = "table4_8cm_20deg"
VALIDATE_TARGET_S = 1.0


def _cold_s(args: list[str], cwd: Path, repeats: int) -> dict:
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        subprocess.run([sys.executable, "-m", "raptar_twin", *args], cwd=cwd, check=True,
                       capture_output=True)
        times.append(time.perf_counter() - t0)
    return {"median_s": statistics.median(times), "min_s": min(times), "max_s": max(times),
            "repeats": repeats}


def main() -> None:
    repeats = int(sys.argv[1]) if len(sys.argv) > 1 else 5
    with tempfile.TemporaryDirectory() as tmp:
        cwd = Path(tmp)
        run_dir = cwd / "run"
        subprocess.run([sys.executable, "-m", "raptar_twin", "run", SCENARIO, "--out",
                        str(run_dir), "--no-rrd"], cwd=cwd, check=True, capture_output=True)
        result = {
            "scenario": SCENARIO,
            "validate": _cold_s(["validate", SCENARIO], cwd, repeats),
            "plan_help": _cold_s(["plan", "--help"], cwd, repeats),
            "report": _cold_s(["report", str(run_dir)], cwd, repeats),
        }
    result["validate"]["target_s"] = VALIDATE_TARGET_S
    result["validate"]["meets_target"] = result["validate"]["median_s"] < VALIDATE_TARGET_S
    write_result("cold_start", result)


if __name__ == "__main__":
    main()
