"""The Dask runner every study shares: self-contained twin campaigns run on a cluster.

A :class:`CampaignTask` carries the scenario's text, so any worker process can parse and run it;
:func:`run_tasks` returns the results in the tasks' order whatever the number of workers, so a
study's tables do not depend on it.

Dask: a ``LocalCluster`` (processes, one thread each) is created inside :func:`run_tasks` only,
never at import; ``scheduler`` connects to an existing cluster instead (its workers need this
package installed).
"""

from __future__ import annotations

import shutil
import tempfile
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from raptar_twin.errors import RaptarError, ScenarioError

DEFAULT_WORKERS = 2
RESULT_KEYS = ("points", "measured", "coverage", "mae_db", "rmse_db", "std_db", "pearson", "snr_db",
               "max_prx_dbm", "peak_theta_deg", "peak_phi_deg", "median_abs_db", "max_abs_db",
               "estimated_lab_s")


@dataclass(frozen=True)
class CampaignTask:
    """One twin campaign, self-contained so any worker process can run it."""

    key: tuple  # ordering key of the result
    scenario_text: str
    scenario_source: str
    seed: int
    day: int
    run_dir: str | None = None  # None: a temporary directory, removed afterwards


def run_campaign_task(task: CampaignTask) -> dict[str, Any]:
    """Worker entry point: parse, run on the twin, return the summary (plus the run dir if kept)."""
    from raptar_twin.campaign.run import run_campaign
    from raptar_twin.scenario.spec import parse_scenario

    scenario = parse_scenario(task.scenario_text, task.scenario_source)
    tmp = None
    run_dir = task.run_dir
    if run_dir is None:
        tmp = tempfile.mkdtemp(prefix="raptar-sweep-")
        run_dir = str(Path(tmp) / "run")
    error = None
    summary: dict[str, Any] = {}
    completeness = None
    try:
        # A temporary run is read for its summary and removed: its report would be thrown away.
        result = run_campaign(scenario, out=run_dir, seed=task.seed, day=task.day, rrd=False,
                              progress=False, plots=tmp is None)
        summary, completeness = result.summary, result.completeness.summary()
    except RaptarError as exc:
        # A faulted campaign (e.g. a contact in this sample's as-built cell) is a result too:
        # it is reported and left out of the statistics instead of killing the whole batch.
        error = f"{type(exc).__name__}: {exc}"
    finally:
        if tmp is not None:
            shutil.rmtree(tmp, ignore_errors=True)
    out = {k: summary.get(k) for k in RESULT_KEYS}
    out.update(key=list(task.key), seed=task.seed, day=task.day, completeness=completeness,
               run_dir=task.run_dir, error=error)
    return out


def run_tasks(tasks: Sequence[CampaignTask], *, scheduler: str | None = None,
              workers: int | None = None,
              progress: Callable[[int, int], None] | None = None) -> list[dict[str, Any]]:
    """Run the tasks on Dask distributed and return their results in the tasks' order.

    ``scheduler``: address of a running scheduler (``tcp://host:8786``); otherwise a LocalCluster
    of ``workers`` processes (default 2) lives for the duration of this call.
    """
    import dask
    from dask.distributed import Client, LocalCluster, as_completed

    if workers is not None and workers < 1:
        raise ScenarioError("<dask>", "workers", f"must be >= 1, got {workers}")
    cluster = None
    if scheduler is None:
        # The workers' statistical profiler samples every task's stack each 10 ms, holding the
        # GIL the campaign needs; nobody reads its profiles here.
        with dask.config.set({"distributed.worker.profile.enabled": False}):
            cluster = LocalCluster(n_workers=workers or DEFAULT_WORKERS, threads_per_worker=1,
                                   processes=True, dashboard_address=":0")
        client = Client(cluster)
    else:
        try:
            client = Client(scheduler, timeout="10s")
        except (OSError, TimeoutError) as exc:
            raise ScenarioError("<dask>", "scheduler",
                                f"cannot connect to {scheduler!r}: {exc}") from None
    try:
        # Longest first (by scan points): the workers then finish together instead of one
        # running the last long campaign alone. Results go back to the tasks' order.
        order = sorted(range(len(tasks)), key=_point_counts(tasks).__getitem__, reverse=True)
        futures = client.map(run_campaign_task, [tasks[i] for i in order], pure=False)
        index = {f.key: i for f, i in zip(futures, order)}
        results: list[dict[str, Any] | None] = [None] * len(futures)
        done = 0
        for future in as_completed(futures):
            results[index[future.key]] = future.result()
            done += 1
            if progress is not None:
                progress(done, len(futures))
        return results  # type: ignore[return-value]
    finally:
        client.close()
        if cluster is not None:
            cluster.close()


def _point_counts(tasks: Sequence[CampaignTask]) -> list[int]:
    """Scan points of each task's scenario (parsed once per distinct scenario)."""
    from raptar_twin.scenario.spec import parse_scenario

    counts: dict[tuple[str, str], int] = {}
    for t in tasks:
        key = (t.scenario_text, t.scenario_source)
        if key not in counts:
            counts[key] = parse_scenario(*key).grid.point_count
    return [counts[(t.scenario_text, t.scenario_source)] for t in tasks]
