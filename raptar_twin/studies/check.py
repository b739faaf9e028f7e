"""CI regression of coverage and accuracy: run scenarios on the twin and judge their bands.

:func:`run_check` runs every scenario (plus a repeat scan with the next noise seed where the
scenario bounds the repeat-scan MAE), evaluates each declared band of ``[expect]`` and, with a
baseline directory, how far each run drifted from the accepted run of the same scenario
(``[expect.baseline]`` tolerances). The result is a list of rows (scenario, metric, value,
band, verdict) that the CLI prints as a table and writes as JUnit XML. :func:`accept_baseline`
stores runs as the new baseline; :func:`suggest` proposes bands from the spread over seeds.
"""

from __future__ import annotations

import json
import math
import shutil
import tempfile
import xml.etree.ElementTree as ET
from collections.abc import Sequence
from dataclasses import dataclass
from importlib import metadata
from pathlib import Path
from typing import Any

from raptar_twin.analysis.metrics import repeat_scan_mae
from raptar_twin.campaign.journal import read_journal
from raptar_twin.campaign.run import open_run
from raptar_twin.errors import InstrumentError, RobotFault, ScenarioError
from raptar_twin.files import write_json_atomic, write_text_atomic
from raptar_twin.records import PointRecord
from raptar_twin.run_layout import RunLayout
from raptar_twin.scenario.spec import Scenario
from raptar_twin.studies.bands import suggest_bands
from raptar_twin.studies.dask_runner import CampaignTask, run_campaign_task, run_tasks

BASELINE_INDEX = "baseline.json"
MAX_INDEX_BYTES = 1 << 20  # an index of thousands of scenarios is a few hundred kB
REPEAT_SEED_OFFSET = 1


@dataclass(frozen=True)
class CheckRow:
    """One judged band of one scenario."""

    scenario: str
    metric: str
    value: float | None
    band: str  # human-readable, e.g. "[1.0, 1.4]", ">= 1.0", "<= 0.3"
    ok: bool

    def value_text(self) -> str:
        if self.value is None:
            return "-"
        return f"{self.value:.4g}"


@dataclass(frozen=True)
class CheckResult:
    rows: tuple[CheckRow, ...]
    run_dirs: dict[str, Path]  # scenario name -> its (first) run directory

    @property
    def ok(self) -> bool:
        return all(r.ok for r in self.rows)

    @property
    def failed(self) -> tuple[CheckRow, ...]:
        return tuple(r for r in self.rows if not r.ok)


def run_check(scenarios: Sequence[Scenario], out_dir: str | Path, *,
              baseline: str | Path | None = None, seed: int = 0, day: int = 0,
              workers: int | None = None, scheduler: str | None = None) -> CheckResult:
    """Run and judge ``scenarios`` (distinct names) into ``out_dir/<scenario>``; see the module
    docstring. A baseline is validated for every scenario before anything runs."""
    _check_distinct(scenarios)
    baselines = {s.name: _baseline_run(Path(baseline), s) for s in scenarios} if baseline else {}
    out = Path(out_dir)
    tasks = []
    for s in scenarios:
        tasks.append(CampaignTask((s.name, 0), s.text, s.source, seed, day, str(out / s.name)))
        if s.expect.repeat_mae_db_max is not None:
            tasks.append(CampaignTask((s.name, 1), s.text, s.source, seed + REPEAT_SEED_OFFSET,
                                      day, str(out / f"{s.name}-repeat")))
    results = ([run_campaign_task(tasks[0])] if len(tasks) == 1 else
               run_tasks(tasks, workers=workers, scheduler=scheduler))
    _raise_faults(results)
    rows: list[CheckRow] = []
    for s in scenarios:
        first = next(r for r in results if r["key"] == [s.name, 0])
        repeat = next((r for r in results if r["key"] == [s.name, 1]), None)
        rows += _judge(s, first, repeat)
        if s.name in baselines and first["error"] is None:
            rows += _baseline_rows(s, baselines[s.name], Path(first["run_dir"]))
    return CheckResult(tuple(rows), {s.name: out / s.name for s in scenarios})


def _raise_faults(results: Sequence[dict[str, Any]]) -> None:
    """A robot or instrument fault is not a regression verdict: it stops the check (exit 3)."""
    for r in results:
        kind, _, message = (r["error"] or "").partition(": ")
        if kind in ("RobotFault", "SafetyViolation"):
            raise RobotFault(f"{r['key'][0]}: {message} (run {r['run_dir']})")
        if kind == "InstrumentError":
            raise InstrumentError(f"{r['key'][0]}: {message} (run {r['run_dir']})")


def _check_distinct(scenarios: Sequence[Scenario]) -> None:
    seen: dict[str, str] = {}
    for s in scenarios:
        if s.name in seen:
            raise ScenarioError(s.source, "name", f"{s.name!r} is also the name of {seen[s.name]}; "
                                "checked scenarios need distinct names")
        seen[s.name] = s.source


def _judge(scenario: Scenario, run: dict[str, Any], repeat: dict[str, Any] | None) -> list[CheckRow]:
    name, expect = scenario.name, scenario.expect
    if run["error"] is not None:
        return [CheckRow(name, "run", None, "completes", False)]
    rows = [CheckRow(name, *judged) for judged in expect.judge(run)]
    if expect.repeat_mae_db_max is not None:
        value = None
        if repeat is not None and repeat["error"] is None:
            value = repeat_scan_mae(_records(run["run_dir"]), _records(repeat["run_dir"])).mae_db
        rows.append(CheckRow(name, *expect.judge_repeat(value)))
    return rows


def _records(run_dir: str | Path) -> tuple[PointRecord, ...]:
    return read_journal(RunLayout(Path(run_dir)).journal).records


# --- baselines ------------------------------------------------------------------------------------

def _baseline_run(baseline: Path, scenario: Scenario) -> Path:
    """The accepted run of ``scenario`` in ``baseline``; refuses another scenario's baseline."""
    run_dir = baseline / scenario.name
    hashes = read_baseline_index(baseline)
    if scenario.name not in hashes or not RunLayout(run_dir).journal.is_file():
        raise ScenarioError(str(baseline), scenario.name, "no accepted run of this scenario; "
                            "baselined: " + (", ".join(sorted(hashes)) or "none"))
    if hashes[scenario.name] != scenario.hash:
        raise ScenarioError(str(run_dir), "scenario_hash",
                            f"the baseline was made from another version of {scenario.name!r} "
                            f"({hashes[scenario.name][:12]}..., this one is "
                            f"{scenario.hash[:12]}...); accept a new baseline")
    return run_dir


def read_baseline_index(baseline: str | Path) -> dict[str, str]:
    """The scenario hashes of a baseline directory's index (``baseline.json``), by scenario
    name; ScenarioError naming the index when it is missing or not what ``check --accept``
    writes."""
    index = Path(baseline) / BASELINE_INDEX
    if not index.is_file():
        raise ScenarioError(str(index), "-", "missing; not a raptar-twin baseline directory "
                            "(make one with check --accept)")
    try:
        with open(index, "rb") as fh:
            raw = fh.read(MAX_INDEX_BYTES + 1)
        if len(raw) > MAX_INDEX_BYTES:
            raise ValueError(f"larger than {MAX_INDEX_BYTES} bytes")
        data = json.loads(raw.decode("utf-8"))
    except (OSError, ValueError, RecursionError) as exc:  # JSON and UTF-8 errors are ValueErrors
        raise ScenarioError(str(index), "-", f"unreadable baseline index: "
                            f"{getattr(exc, 'strerror', None) or exc or type(exc).__name__}"
                            ) from None
    hashes = data.get("scenarios") if isinstance(data, dict) else None
    if not isinstance(hashes, dict) or not all(isinstance(v, str) for v in hashes.values()):
        raise ScenarioError(str(index), "scenarios", "must be an object of scenario names and "
                            f"their scenario hashes, got {type(hashes).__name__}")
    return hashes


def baseline_index_problem(baseline: str | Path) -> str | None:
    """Why an existing index of ``baseline`` cannot be read (None: none there, or a good one):
    what ``check --accept`` says before it replaces that index."""
    if not (Path(baseline) / BASELINE_INDEX).exists():
        return None
    try:
        read_baseline_index(baseline)
    except ScenarioError as exc:
        return str(exc)
    return None


def _baseline_rows(scenario: Scenario, base_dir: Path, run_dir: Path) -> list[CheckRow]:
    tol = scenario.expect.baseline
    base, now = open_run(base_dir), open_run(run_dir)
    name = scenario.name
    diff = _power_differences(base.records, now.records)
    rows = [CheckRow(name, *judged) for judged in tol.judge(base.metrics, now.metrics, diff)]
    valid_base = {r.scan_key for r in base.records if r.valid}
    valid_now = {r.scan_key for r in now.records if r.valid}
    lost, gained = len(valid_base - valid_now), len(valid_now - valid_base)
    rows.append(CheckRow(name, "baseline.points_lost", lost, "== 0", lost == 0))
    rows.append(CheckRow(name, "baseline.points_gained", gained, "(reported)", True))
    return rows


def _power_differences(base: Sequence[PointRecord], now: Sequence[PointRecord]) -> list[float]:
    """|P_now - P_base| (dB) at every (index, polarization) valid in both runs."""
    a = {r.scan_key: r.power_dbm for r in base if r.valid}
    return [abs(r.power_dbm - a[r.scan_key]) for r in now if r.valid and r.scan_key in a]


def accept_baseline(result: CheckResult, scenarios: Sequence[Scenario],
                    baseline: str | Path) -> Path:
    """Store the checked runs as the baseline directory (replacing earlier runs of the same
    scenarios, and an index that cannot be read), with the project version and scenario
    hashes so a stale baseline is refused."""
    baseline = Path(baseline)
    index_path = baseline / BASELINE_INDEX
    # An index that cannot be read is replaced (the runs it named stay, unindexed): accepting
    # is how a broken baseline is repaired. baseline_index_problem says so beforehand.
    hashes = {} if baseline_index_problem(baseline) or not index_path.exists() \
        else read_baseline_index(baseline)
    index: dict[str, Any] = {"scenarios": hashes}
    baseline.mkdir(parents=True, exist_ok=True)
    for s in scenarios:
        staged = Path(tempfile.mkdtemp(prefix=f".{s.name}.", dir=baseline))
        shutil.copytree(result.run_dirs[s.name], staged / "run")
        target = baseline / s.name
        if target.exists():
            shutil.rmtree(target)
        (staged / "run").rename(target)
        staged.rmdir()
        index["scenarios"][s.name] = s.hash
    index["raptar_twin_version"] = metadata.version("raptar-twin")
    return write_json_atomic(index_path, index)


# --- reports --------------------------------------------------------------------------------------

def table_lines(result: CheckResult) -> list[str]:
    """A fixed-width table that reads well in a CI log."""
    width = max([len(r.scenario) for r in result.rows] + [8])
    metric_w = max([len(r.metric) for r in result.rows] + [6])
    lines = [f"{'scenario':<{width}}  {'metric':<{metric_w}}  {'value':>10}  {'band':<20}  verdict"]
    for r in result.rows:
        lines.append(f"{r.scenario:<{width}}  {r.metric:<{metric_w}}  {r.value_text():>10}  "
                     f"{r.band:<20}  {'ok' if r.ok else 'FAIL'}")
    return lines


def write_junit(result: CheckResult, path: str | Path) -> Path:
    """JUnit XML: one test case per scenario and band, failures carrying value and band."""
    suite = ET.Element("testsuite", name="raptar-twin check", tests=str(len(result.rows)),
                       failures=str(len(result.failed)), errors="0")
    for r in result.rows:
        case = ET.SubElement(suite, "testcase", classname=r.scenario, name=r.metric)
        if not r.ok:
            failure = ET.SubElement(case, "failure", message=f"{r.metric} {r.value_text()} "
                                    f"outside {r.band}")
            failure.text = f"{r.scenario}: {r.metric} = {r.value_text()}, band {r.band}"
    root = ET.Element("testsuites")
    root.append(suite)
    ET.indent(root)
    return write_text_atomic(path, ET.tostring(root, encoding="unicode") + "\n")


def suggest(scenario: Scenario, out_dir: str | Path, *, seeds: int = 5, day: int = 0,
            workers: int | None = None) -> dict[str, tuple[float, float]]:
    """Bands for ``scenario`` from ``seeds`` noise seeds (see :mod:`raptar_twin.studies.bands`)."""
    if seeds < 2:
        raise ScenarioError("<check>", "seeds", f"must be >= 2 to see a spread, got {seeds}")
    out = Path(out_dir)
    tasks = [CampaignTask((scenario.name, i), scenario.text, scenario.source, i, day,
                          str(out / f"{scenario.name}-seed{i}")) for i in range(seeds)]
    results = run_tasks(tasks, workers=workers)
    failed = [r["error"] for r in results if r["error"]]
    if failed:
        raise ScenarioError(scenario.source, "<run>", f"{len(failed)} seed(s) faulted: {failed[0]}")
    return suggest_bands(results)


def bands_toml(bands: dict[str, tuple[float, float]]) -> str:
    """``metric = [low, high]`` lines ready to paste under ``[expect]``."""
    return "".join(f"{m} = [{_num(lo)}, {_num(hi)}]\n" for m, (lo, hi) in bands.items())


def _num(value: float) -> str:
    return repr(float(value)) if math.isfinite(value) else "nan"
