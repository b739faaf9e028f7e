"""Mutation testing of a few core modules with mutmut 3, each against its own fast test selection.

    pip install "mutmut==3.8.*"
    python tools/mutation.py                                # every module below
    python tools/mutation.py --modules records,validity     # a subset (key or source path)
    python tools/mutation.py --budget 300 --max-children 1  # per-module wall-clock budget (s)

Writes ``bench/results/mutation.json`` (entries of modules not run this time are kept from the
previous file) and prints a short table.

How it drives mutmut
--------------------
mutmut 3 takes its configuration only from ``[tool.mutmut]`` in ``./pyproject.toml`` or
``[mutmut]`` in ``./setup.cfg`` (no command-line options), and keeps its state in ``./mutants/``.
A single checked-in section cannot express "this module, these tests", so every module gets its
own workspace, ``mutants/<key>/`` (git-ignored), holding:

* symlinks to ``raptar_twin/``, ``tests/``, ``assets/``, ``scenarios/`` of this checkout,
* a ``pyproject.toml`` = the project's own (pytest settings included) + a generated
  ``[tool.mutmut]`` section: ``source_paths = ["raptar_twin"]`` (the whole package is copied, so
  ``mutants/raptar_twin`` is a complete package that shadows the editable install),
  ``only_mutate = [<the module>]`` and ``pytest_add_cli_args_test_selection = [<its tests>]``.

``mutmut run`` is then started in that workspace; it copies the package to
``mutants/<key>/mutants/``, puts that directory first on ``sys.path`` and drops the workspace
from it, so the tests import the mutated copy rather than ``/work/main/raptar_twin`` (the
editable finder sits at the end of ``sys.meta_path`` and is reached only for names the copy lacks,
e.g. the ``raptar_twin.assets`` data package). mutmut's forced-fail run (every trampoline raises)
proves that before any mutant is tried, and the script refuses a result with zero kills.

The workspace is rebuilt from scratch each run (``--keep`` reuses it), because mutmut's copy step
skips files that already exist and would otherwise test stale copies of modules edited since.
Note that mutmut 3 only mutates code inside functions and methods: module-level constants and
class-level defaults are never mutated.
"""

from __future__ import annotations

import argparse
import datetime as _dt
import hashlib
import importlib.util
import json
import os
import re
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
DEFAULT_OUTPUT = REPO / "bench" / "results" / "mutation.json"
DEFAULT_WORKDIR = REPO / "mutants"

# key -> (module under mutation, tests that are run against it)
MODULES: dict[str, tuple[str, list[str]]] = {
    "validity": ("raptar_twin/rf/validity.py", ["tests/unit/test_rf_validity.py"]),
    "metrics": ("raptar_twin/analysis/metrics.py", ["tests/unit/test_metrics.py"]),
    "records": ("raptar_twin/records.py", ["tests/unit/test_journal.py"]),
    "scpi": (
        "raptar_twin/backends/pxa/scpi.py",
        ["tests/unit/test_trace_analysis.py", "tests/protocol/test_pxa_sim.py"],
    ),
    "geometry": ("raptar_twin/geometry.py", ["tests/unit/test_geometry.py"]),
    "trajectory": ("raptar_twin/motion/trajectory.py", ["tests/unit/test_trajectory.py"]),
    "journal": ("raptar_twin/campaign/journal.py", ["tests/unit/test_journal.py"]),
    # the scenario's table validator and the section modules split out of the loader
    "toml_table": (
        "raptar_twin/toml_table.py",
        ["tests/unit/test_scenario.py", "tests/unit/test_limit_ranges.py", "tests/unit/test_rig_spec.py"],
    ),
    "grid_spec": (
        "raptar_twin/scenario/grid_spec.py",
        ["tests/unit/test_scenario.py", "tests/unit/test_limit_ranges.py", "tests/unit/test_grid.py"],
    ),
    "expect_spec": (
        "raptar_twin/scenario/expect_spec.py",
        ["tests/unit/test_expect_boundaries.py", "tests/unit/test_scenario.py"],
    ),
    "faults_spec": (
        "raptar_twin/scenario/faults_spec.py",
        ["tests/unit/test_faults.py", "tests/unit/test_limit_ranges.py", "tests/unit/test_fault_limits.py"],
    ),
    "files": (
        "raptar_twin/files.py",
        ["tests/unit/test_study_file_modes.py", "tests/unit/test_journal.py"],
    ),
    "status_model": (
        "raptar_twin/backends/pxa/status_model.py",
        ["tests/protocol/test_pxa_emulator.py", "tests/protocol/test_scpi_conformance.py"],
    ),
    "near_field_transform": (
        "raptar_twin/rf/near_field_transform.py",
        ["tests/unit/test_near_field_transform.py", "tests/unit/test_openems_patch.py"],
    ),
    "swept_response": ("raptar_twin/backends/pxa/swept_response.py", ["tests/protocol/test_swept_fmcw.py"]),
    # field physics
    "spherical_waves": ("raptar_twin/rf/spherical_waves.py", ["tests/unit/test_spherical_waves.py"]),
}

# Linked into each workspace. tests/conftest.py resolves REPO_ROOT from its own (copied) location,
# so the data directories it reads are copied next to the mutated package as well (also_copy).
LINKED = ["raptar_twin", "tests", "assets", "scenarios"]
ALSO_COPY = ["assets", "scenarios"]

# mutmut 3.x exit-code -> status table (mutmut.stats.status_by_exit_code); used if it cannot be imported.
_FALLBACK_STATUS = {
    1: "killed", 3: "killed", 0: "survived", 5: "no tests", 2: "check was interrupted by user",
    None: "not checked", 33: "no tests", 34: "skipped", 35: "suspicious", 36: "timeout",
    37: "caught by type check", -24: "timeout", 24: "timeout", 152: "timeout", 255: "timeout",
    -11: "segfault", -9: "segfault",
}  # fmt: skip


def status_of(exit_code: int | None) -> str:
    try:
        from mutmut.stats import status_by_exit_code  # mutmut >= 3.5 layout
    except ImportError:
        try:
            from mutmut.__main__ import status_by_exit_code  # older 3.x
        except ImportError:
            return _FALLBACK_STATUS.get(exit_code, "suspicious")
    return status_by_exit_code[exit_code]


def mutmut_executable() -> str:
    exe = Path(sys.executable).with_name("mutmut")
    if exe.exists():
        return str(exe)
    found = shutil.which("mutmut")
    if not found:
        sys.exit('mutmut is not installed in this environment: pip install "mutmut==3.8.*"')
    return found


def mutmut_version() -> str:
    try:
        from importlib.metadata import version

        return version("mutmut")
    except Exception:  # noqa: BLE001
        return "unknown"


def git_head() -> str | None:
    try:
        out = subprocess.run(
            ["git", "rev-parse", "HEAD"], cwd=REPO, capture_output=True, text=True, check=True
        )
    except (OSError, subprocess.CalledProcessError):
        return None
    return out.stdout.strip()


def resolve_modules(spec: str | None) -> list[str]:
    if not spec:
        return list(MODULES)
    keys = []
    by_path = {path: key for key, (path, _) in MODULES.items()}
    for item in (s.strip() for s in spec.split(",")):
        if not item:
            continue
        if item in MODULES:
            keys.append(item)
        elif item in by_path:
            keys.append(by_path[item])
        elif f"raptar_twin/{item}" in by_path:
            keys.append(by_path[f"raptar_twin/{item}"])
        else:
            sys.exit(f"unknown module {item!r}; choose from {', '.join(MODULES)}")
    return list(dict.fromkeys(keys))


def _toml_list(items: list[str]) -> str:
    return "[" + ", ".join(json.dumps(i) for i in items) + "]"


def base_pytest_args() -> list[str]:
    args = ["-p", "no:cacheprovider"]
    if importlib.util.find_spec("hypothesis") is not None:
        args.append("--hypothesis-seed=0")  # same examples every run: repeatable kill/survive
    return args


def mutmut_section(source: str, tests: list[str], extra_pytest_args: list[str] = ()) -> str:
    return "\n".join(
        [
            "",
            "# --- generated by tools/mutation.py for this workspace only ---",
            "[tool.mutmut]",
            'source_paths = ["raptar_twin"]',
            f"only_mutate = {_toml_list([source])}",
            f"also_copy = {_toml_list(ALSO_COPY)}",
            f"pytest_add_cli_args_test_selection = {_toml_list(tests)}",
            f"pytest_add_cli_args = {_toml_list(base_pytest_args() + list(extra_pytest_args))}",
            "use_git_change_detection = false",
            "",
        ]
    )


def project_pyproject_without_mutmut() -> str:
    text = (REPO / "pyproject.toml").read_text("utf-8")
    # A checked-in [tool.mutmut] (if someone adds one) would clash with the generated section.
    return re.sub(r"(?ms)^\[tool\.mutmut\]\s*$.*?(?=^\[|\Z)", "", text)


def prepare_workspace(ws: Path, source: str, tests: list[str], keep: bool, extra_pytest_args: list[str]) -> None:
    if ws.exists() and not keep:
        shutil.rmtree(ws)
    ws.mkdir(parents=True, exist_ok=True)
    for name in LINKED:
        link = ws / name
        if not link.is_symlink() and not link.exists() and (REPO / name).exists():
            link.symlink_to(REPO / name, target_is_directory=True)
    # tests/conftest.py looks for REPO_ROOT.parent / "shared"; REPO_ROOT is <ws>/mutants there.
    shared = REPO.parent / "shared"
    if shared.is_dir() and not (ws / "shared").exists():
        (ws / "shared").symlink_to(shared, target_is_directory=True)
    (ws / "pyproject.toml").write_text(
        project_pyproject_without_mutmut() + mutmut_section(source, tests, extra_pytest_args), "utf-8"
    )


def run_mutmut(ws: Path, budget_s: float, max_children: int, log_path: Path) -> dict:
    """Run ``mutmut run`` in ``ws`` for at most ``budget_s`` seconds (then interrupt it)."""
    cmd = [mutmut_executable(), "run", "--max-children", str(max_children)]
    env = dict(os.environ)
    env.pop("MUTANT_UNDER_TEST", None)
    env.setdefault("PYTHONHASHSEED", "0")
    t0 = time.monotonic()
    budget_hit = False
    with open(log_path, "w") as log:
        proc = subprocess.Popen(
            cmd, cwd=ws, stdout=log, stderr=subprocess.STDOUT, env=env, start_new_session=True
        )
        try:
            proc.wait(timeout=budget_s)
        except subprocess.TimeoutExpired:
            budget_hit = True
            # mutmut handles Ctrl-C: stops its workers and keeps the results recorded so far.
            for sig, grace in ((signal.SIGINT, 60), (signal.SIGTERM, 15), (signal.SIGKILL, 5)):
                try:
                    os.killpg(proc.pid, sig)
                except ProcessLookupError:
                    break
                try:
                    proc.wait(timeout=grace)
                    break
                except subprocess.TimeoutExpired:
                    continue
        except KeyboardInterrupt:
            os.killpg(proc.pid, signal.SIGINT)
            proc.wait(timeout=60)
            raise
    return {
        "returncode": proc.returncode,
        "elapsed_s": round(time.monotonic() - t0, 1),
        "budget_hit": budget_hit,
    }


def read_results(ws: Path, source: str) -> dict[str, int | None]:
    meta = ws / "mutants" / (source + ".meta")
    if not meta.exists():
        return {}
    return json.loads(meta.read_text())["exit_code_by_key"]


_DIFF_HELPER = r"""
import json, sys
names, path = json.loads(sys.argv[1]), sys.argv[2]
try:
    from mutmut.mutation.diff_apply import get_diff_for_mutant
except ImportError:
    from mutmut.__main__ import get_diff_for_mutant
out = {}
for n in names:
    try:
        out[n] = get_diff_for_mutant(n, path=path)
    except Exception as e:
        out[n] = None
print(json.dumps(out))
"""


def mutant_diffs(ws: Path, source: str, names: list[str]) -> dict[str, str]:
    """The diff mutmut shows for each mutant (``mutmut show NAME``), fetched in one process."""
    if not names:
        return {}
    diffs: dict[str, str | None] = {}
    proc = subprocess.run(
        [sys.executable, "-c", _DIFF_HELPER, json.dumps(names), source],
        cwd=ws, capture_output=True, text=True, check=False,
    )  # fmt: skip
    if proc.returncode == 0:
        try:
            diffs = json.loads(proc.stdout.strip().splitlines()[-1])
        except (ValueError, IndexError):
            diffs = {}
    for n in names:  # fall back to the public command for anything the helper could not do
        if not diffs.get(n):
            shown = subprocess.run(
                [mutmut_executable(), "show", n], cwd=ws, capture_output=True, text=True, check=False
            )
            lines = shown.stdout.splitlines()
            diffs[n] = "\n".join(lines[1:] if lines and lines[0].startswith("# ") else lines)
    return {n: diffs[n] or "" for n in names}


def one_line(diff: str) -> str:
    """``old -> new`` from the changed lines of a unified diff."""
    minus = [ln[1:].strip() for ln in diff.splitlines() if ln.startswith("-") and not ln.startswith("---")]
    plus = [ln[1:].strip() for ln in diff.splitlines() if ln.startswith("+") and not ln.startswith("+++")]
    return f"{' | '.join(minus) or '(nothing)'}  ->  {' | '.join(plus) or '(removed)'}"


def summarise(key: str, source: str, tests: list[str], ws: Path, run: dict, extra_pytest_args: list[str]) -> dict:
    codes = read_results(ws, source)
    statuses = {name: status_of(code) for name, code in codes.items()}
    count = lambda *s: sum(1 for v in statuses.values() if v in s)
    total = len(statuses)
    killed = count("killed", "caught by type check")
    survived_names = sorted((n for n, s in statuses.items() if s == "survived"), key=_natural)
    diffs = mutant_diffs(ws, source, survived_names)
    log_text = (ws / "mutmut-run.log").read_text(errors="replace")
    forced_fail_ok = "Running forced fail test" in log_text and "Unable to force test failures" not in log_text
    entry = {
        "module": source,
        "tests": tests,
        "extra_pytest_args": extra_pytest_args,
        "total": total,
        "killed": killed,
        "survived": len(survived_names),
        "timeout": count("timeout"),
        "suspicious": count("suspicious", "segfault"),
        "no_tests": count("no tests"),
        "not_checked": count("not checked", "check was interrupted by user", "skipped"),
        "score": round(killed / total, 4) if total else None,
        "survivors": [
            {"name": n, "change": one_line(diffs[n]), "diff": diffs[n]} for n in survived_names
        ],
        "mutmut_version": mutmut_version(),
        "git_head": git_head(),
        "source_sha256": hashlib.sha256((REPO / source).read_bytes()).hexdigest(),
        "finished_at": _dt.datetime.now(_dt.UTC).isoformat(timespec="seconds"),
        "elapsed_s": run["elapsed_s"],
        "budget_hit": run["budget_hit"],
        "mutmut_returncode": run["returncode"],
        "forced_fail_check": "passed" if forced_fail_ok else "not reached / failed",
        "log": os.path.relpath(ws / "mutmut-run.log", REPO),
    }
    problems = []
    if "failed to collect stats" in log_text or "Failed to run clean test" in log_text:
        problems.append(
            "the selected tests fail on the UNMUTATED code (see the log); fix them or deselect "
            "the failing ones with --pytest-arg=--deselect=... -- no mutant was tried"
        )
    elif not total:
        problems.append("mutmut produced no mutants (see the log)")
    elif not forced_fail_ok:
        problems.append("mutmut's forced-fail check did not pass: tests may import the unmutated package")
    elif not killed and entry["not_checked"] < total:
        problems.append("no mutant was killed: tests are probably not importing the mutated copy")
    if run["returncode"] not in (0, None) and not run["budget_hit"]:
        problems.append(f"mutmut exited with {run['returncode']}")
    if problems and not killed:
        entry["score"] = None  # nothing was actually tested: a 0% would be misleading
    entry["problems"] = problems
    return entry


def _natural(name: str) -> tuple:
    return tuple(int(t) if t.isdigit() else t for t in re.split(r"(\d+)", name))


def print_table(entries: list[dict]) -> None:
    head = f"{'module':38} {'total':>5} {'killed':>6} {'surv':>5} {'t/o':>4} {'susp':>4} {'nt':>3} {'unchk':>5} {'score':>6} {'time':>6}"
    print(head)
    print("-" * len(head))
    for e in entries:
        score = "-" if e["score"] is None else f"{100 * e['score']:.1f}%"
        flag = " (budget hit)" if e["budget_hit"] else ""
        print(
            f"{e['module']:38} {e['total']:>5} {e['killed']:>6} {e['survived']:>5} {e['timeout']:>4} "
            f"{e['suspicious']:>4} {e['no_tests']:>3} {e['not_checked']:>5} {score:>6} {e['elapsed_s']:>5.0f}s{flag}"
        )
        for p in e["problems"]:
            print(f"    !! {p}")


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--modules", help=f"comma-separated keys or paths (default: all of {','.join(MODULES)})")
    ap.add_argument("--budget", type=float, default=900.0, help="wall-clock seconds per module (default 900)")
    ap.add_argument("--max-children", type=int, default=1, help="parallel mutant workers (default 1)")
    ap.add_argument("--output", type=Path, default=DEFAULT_OUTPUT)
    ap.add_argument("--workdir", type=Path, default=DEFAULT_WORKDIR, help="workspaces root (git-ignored)")
    ap.add_argument("--keep", action="store_true", help="reuse existing workspaces (mutmut resumes)")
    ap.add_argument(
        "--pytest-arg", action="append", default=[], metavar="ARG",
        help="extra pytest argument for every run, repeatable (e.g. --pytest-arg=--deselect=tests/x.py::test_y)",
    )  # fmt: skip
    ap.add_argument("--list", action="store_true", help="list the module -> tests mapping and exit")
    args = ap.parse_args(argv)

    if args.list:
        for key, (src, tests) in MODULES.items():
            print(f"{key:11} {src:38} {' '.join(tests)}")
        return 0

    keys = resolve_modules(args.modules)
    mutmut_executable()  # fail early with an install hint
    results: dict = {}
    if args.output.exists():
        try:
            results = json.loads(args.output.read_text()).get("modules", {})
        except (ValueError, AttributeError):
            results = {}

    entries = []
    for key in keys:
        source, tests = MODULES[key]
        ws = args.workdir.resolve() / key
        print(f"[{key}] mutmut on {source} with {' '.join(tests)} (budget {args.budget:.0f}s) ...", flush=True)
        prepare_workspace(ws, source, tests, args.keep, args.pytest_arg)
        run = run_mutmut(ws, args.budget, args.max_children, ws / "mutmut-run.log")
        entry = summarise(key, source, tests, ws, run, args.pytest_arg)
        results[key] = entry
        entries.append(entry)
        print(
            f"[{key}] {entry['killed']}/{entry['total']} killed, {entry['survived']} survived "
            f"in {entry['elapsed_s']:.0f}s",
            flush=True,
        )
        # write after every module so an interrupted run keeps what it has
        args.output.parent.mkdir(parents=True, exist_ok=True)
        args.output.write_text(json.dumps({"tool": "mutmut", "modules": results}, indent=2) + "\n")

    print()
    print_table(entries)
    print(f"\nwrote {args.output}")
    return 1 if any(e["problems"] for e in entries) else 0


if __name__ == "__main__":
    sys.exit(main())
