"""Install the project into a fresh virtual environment for every Python found on this machine
and run the 8 cm Table IV scenario with each; print and write a JSON report per version.

    python tools/python_matrix.py [--pythons python3.11,python3.12,python3.13] [--out FILE]

A version fails at the first step that fails (venv, ``pip install .``, the run); the report
keeps the last lines of that step's output. The supported range in pyproject.toml
(``requires-python``) is what this script found to work.
"""

from __future__ import annotations

import argparse
import json
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
CANDIDATES = ("python3.10", "python3.11", "python3.12", "python3.13", "python3.14")
SCENARIO = "table4_8cm_20deg"
TAIL_CHARS = 1500


def _step(cmd: list[str], cwd: Path, timeout_s: float) -> tuple[bool, str, float]:
    t0 = time.perf_counter()
    try:
        proc = subprocess.run(cmd, cwd=cwd, capture_output=True, text=True, timeout=timeout_s)
    except subprocess.TimeoutExpired:
        return False, f"timed out after {timeout_s:g} s", time.perf_counter() - t0
    out = (proc.stdout + proc.stderr)[-TAIL_CHARS:]
    return proc.returncode == 0, out, time.perf_counter() - t0


def _interpreters(python: str) -> list[str]:
    """``python`` on PATH, then pyenv's installed versions (shims answer only for the active ones)."""
    found = [p for p in (shutil.which(python),) if p]
    minor = python.removeprefix("python")
    found += sorted(str(p) for p in (Path.home() / ".pyenv" / "versions").glob(f"{minor}.*/bin/{python}"))
    return found


def try_python(python: str, work: Path) -> dict:
    version, exe = "", None
    for candidate in _interpreters(python):
        version = subprocess.run([candidate, "-c", "import sys; print(sys.version.split()[0])"],
                                 capture_output=True, text=True).stdout.strip()
        if version:
            exe = candidate
            break
    if exe is None:
        return {"python": python, "found": False}
    result: dict = {"python": python, "version": version, "found": True, "executable": exe}
    venv = work / f"venv-{version}"
    steps = [("venv", [exe, "-m", "venv", str(venv)], 120),
             ("install", [str(venv / "bin" / "pip"), "install", "-q", str(REPO)], 1800),
             ("run", [str(venv / "bin" / "raptar-twin"), "run", SCENARIO, "--out",
                      str(work / f"run-{version}"), "--no-rrd", "--json"], 600)]
    for name, cmd, timeout_s in steps:
        ok, out, seconds = _step(cmd, work, timeout_s)
        result[f"{name}_s"] = round(seconds, 1)
        if not ok:
            result.update(ok=False, failed_step=name, output_tail=out)
            return result
        if name == "run":
            summary = json.loads(out.strip().splitlines()[-1])
            result["run"] = {k: summary[k] for k in ("points", "measured", "mae_db", "pearson")}
    result["ok"] = True
    return result


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--pythons", default=",".join(CANDIDATES))
    parser.add_argument("--out", default=str(REPO / "bench" / "results" / "python_matrix.json"))
    args = parser.parse_args(argv)
    with tempfile.TemporaryDirectory(prefix="raptar-pymatrix-") as tmp:
        rows = [try_python(p.strip(), Path(tmp)) for p in args.pythons.split(",") if p.strip()]
    found = [r for r in rows if r["found"]]
    for r in found:
        verdict = "ok" if r["ok"] else f"FAILED at {r['failed_step']}"
        print(f"{r['version']:>8}  {verdict}  {r.get('run', '')}")
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    Path(args.out).write_text(json.dumps(rows, indent=2))
    print(f"wrote {args.out}")
    return 0 if found and all(r["ok"] for r in found if r["version"].startswith("3.11")) else 1


if __name__ == "__main__":
    sys.exit(main())
