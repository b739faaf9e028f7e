"""Cold start of the CLI, each command a fresh process (median, fastest and slowest of N runs,
wall time): the quick answers ``status`` of a finished run, ``station``, ``validate`` of a
shipped scenario and ``--help``, target <= 0.5 s each; for scale ``plan --help`` and ``report``
of the same run (which draws every figure).

    python bench/bench_cold_start.py [N]
"""

from __future__ import annotations

import resource
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from _common import write_result

SCENARIO = "table4_8cm_20deg"
#: The commands a user types to ask something quick, and their target.
QUICK_TARGET_S = 0.5


def _children_cpu_s() -> float:
    usage = resource.getrusage(resource.RUSAGE_CHILDREN)
    return usage.ru_utime + usage.ru_stime


def _cold_s(args: list[str], cwd: Path, repeats: int, *, module: bool = True) -> dict:
    """Wall time, and the child's CPU time (user + system), which a loaded machine inflates far
    less: on a shared 2-core machine the wall time says how long a user waits under that load,
    the CPU time what the command costs."""
    times, cpu = [], []
    command = [sys.executable, "-m", "raptar_twin", *args] if module else [sys.executable, *args]
    for _ in range(repeats):
        c0, t0 = _children_cpu_s(), time.perf_counter()
        subprocess.run(command, cwd=cwd, check=True, capture_output=True)
        times.append(time.perf_counter() - t0)
        cpu.append(_children_cpu_s() - c0)
    return {"median_s": statistics.median(times), "min_s": min(times), "max_s": max(times),
            "cpu_median_s": statistics.median(cpu), "repeats": repeats}


def main() -> None:
    repeats = int(sys.argv[1]) if len(sys.argv) > 1 else 5
    with tempfile.TemporaryDirectory() as tmp:
        cwd = Path(tmp)
        run_dir = cwd / "run"
        subprocess.run([sys.executable, "-m", "raptar_twin", "run", SCENARIO, "--out",
                        str(run_dir), "--no-rrd"], cwd=cwd, check=True, capture_output=True)
        quick = {"status": ["status", str(run_dir)], "station": ["station"],
                 "validate": ["validate", SCENARIO], "help": ["--help"]}
        # The interpreter alone, under the same load: what no change to the package can save.
        result = {"scenario": SCENARIO, "quick_target_s": QUICK_TARGET_S,
                  "python_alone": _cold_s(["-c", "pass"], cwd, repeats, module=False)}
        for name, args in quick.items():
            result[name] = _cold_s(args, cwd, repeats)
            result[name]["meets_target"] = result[name]["median_s"] <= QUICK_TARGET_S
        result["plan_help"] = _cold_s(["plan", "--help"], cwd, repeats)
        result["report"] = _cold_s(["report", str(run_dir)], cwd, repeats)
    result["all_quick_meet_target"] = all(result[name]["meets_target"] for name in quick)
    write_result("cold_start", result)


if __name__ == "__main__":
    main()
