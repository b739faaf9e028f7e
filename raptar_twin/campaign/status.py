"""Where a run stands, read from its files while it may still be running in another process.

:func:`run_status` only reads: meta.json, the scenario copy and the journal (a torn last line,
a write in progress, is ignored), and asks the journal's lock whether a process holds it. The
remaining time is extrapolated from the points settled so far: lab time per point from the
journal's lab timeline, wall time per point from its wall-clock stamps. The exit is the one
meta.json's last session recorded; a session still marked ``"running"`` that no process holds
(neither the run directory's session lock, :mod:`~raptar_twin.campaign.run_lock`, nor the
journal's) was killed (or crashed) before it could record its end: ``"killed"``. A session holds
the directory from before its first write to after its report, so a live run is never "killed".

What is not a run directory is refused (ScenarioError), not shown as a run: a meta.json without
the fields every run's meta.json carries, a missing scenario copy, a journal that is not a
regular file (a symlink, a FIFO, a link loop).
"""

from __future__ import annotations

import fcntl
import os
import stat
from dataclasses import dataclass
from datetime import datetime
from pathlib import Path
from typing import Any

from raptar_twin.campaign.journal import JOURNAL_NAME, load_meta, read_journal
from raptar_twin.campaign.provenance import last_exit
from raptar_twin.campaign.run_lock import held_by_another_process
from raptar_twin.errors import ScenarioError
from raptar_twin.records import TERMINAL_STATUSES, PointRecord, latest_by_key
from raptar_twin.run_layout import RunLayout

#: Wall-clock rate from the most recent settled points only (a resumed run restarts the clock).
WALL_RATE_POINTS = 20


@dataclass(frozen=True)
class RunStatus:
    """A run directory's progress. Times in seconds; None where the journal cannot tell yet."""

    run_dir: Path
    scenario: str
    points: int
    settled: int
    measured: int
    faults: tuple[PointRecord, ...]
    last: PointRecord | None
    running: bool
    finished: bool
    lab_elapsed_s: float
    lab_left_s: float | None
    wall_left_s: float | None
    sessions: int = 0
    exit_status: str | None = None  # None: a run made before sessions were recorded
    exit_code: int | None = None

    def to_json_dict(self) -> dict[str, Any]:
        last = None if self.last is None else {
            k: getattr(self.last, k) for k in ("index", "phi_deg", "theta_deg", "radius_m",
                                               "polarization", "status", "power_dbm",
                                               "lab_time_s", "wall_time_utc")}
        return {"run_dir": str(self.run_dir), "scenario": self.scenario, "points": self.points,
                "settled": self.settled, "measured": self.measured, "running": self.running,
                "finished": self.finished, "lab_elapsed_s": self.lab_elapsed_s,
                "lab_left_s": self.lab_left_s, "wall_left_s": self.wall_left_s,
                "sessions": self.sessions, "exit_status": self.exit_status,
                "exit_code": self.exit_code,
                "faults": [{"index": r.index, "lab_time_s": r.lab_time_s, "reason": r.reason}
                           for r in self.faults], "last": last}


def _locked_by_another_process(journal: Path) -> bool:
    if not journal.exists():
        return False
    # Non-blocking: a FIFO in the journal's place must not hang (the journal read refuses it).
    fd = os.open(journal, os.O_RDONLY | os.O_NONBLOCK | os.O_CLOEXEC)
    try:
        try:
            fcntl.flock(fd, fcntl.LOCK_SH | fcntl.LOCK_NB)
        except OSError:
            return True
        fcntl.flock(fd, fcntl.LOCK_UN)
    finally:
        os.close(fd)
    return False


NOT_A_RUN = "not a raptar-twin run directory"


def _check_run_meta(run_dir: Path, meta: dict[str, Any]) -> None:
    """Refuse a meta.json that is not a run's: every run's meta.json carries its scenario's hash
    and journal version (written with it), and its sessions are a list of objects."""
    path = str(RunLayout(run_dir).meta)
    if not isinstance(meta.get("scenario_hash"), str):
        raise ScenarioError(path, "scenario_hash", f"missing or not a string; {NOT_A_RUN}")
    if "journal_schema_version" not in meta:
        raise ScenarioError(path, "journal_schema_version", f"missing; {NOT_A_RUN}")
    points = meta.get("points", 0)
    if isinstance(points, bool) or not isinstance(points, int) or points < 0:
        raise ScenarioError(path, "points", f"must be a count >= 0, got {points!r}")
    sessions = meta.get("sessions", [])
    if not isinstance(sessions, list) or not all(
            isinstance(s, dict) and isinstance(s.get("exit", {}), dict) for s in sessions):
        raise ScenarioError(path, "sessions", "must be a list of session objects, each with an "
                            f"exit object; {NOT_A_RUN}")


def _check_run_files(run_dir: Path) -> None:
    """The scenario copy and (once the scan started) the journal are regular files of the run
    directory itself: a link is not followed out of it, a FIFO is never opened."""
    layout = RunLayout(run_dir)
    for path, required in ((layout.scenario, True), (layout.journal, False)):
        try:
            mode = os.lstat(path).st_mode
        except FileNotFoundError:
            if required:
                raise ScenarioError(str(path), "-", f"missing; {NOT_A_RUN}") from None
            continue
        if not stat.S_ISREG(mode):
            kind = "a symbolic link" if stat.S_ISLNK(mode) else "not a regular file"
            raise ScenarioError(str(path), "-", f"{kind}; a run directory's files are its own "
                                "regular files")


def _wall_s(record: PointRecord) -> float | None:
    try:
        return datetime.fromisoformat(record.wall_time_utc).timestamp()
    except ValueError:
        return None


def _wall_per_point_s(settled: list[PointRecord]) -> float | None:
    stamps = [t for t in (_wall_s(r) for r in settled[-WALL_RATE_POINTS:]) if t is not None]
    if len(stamps) < 2 or stamps[-1] <= stamps[0]:
        return None
    return (stamps[-1] - stamps[0]) / (len(stamps) - 1)


def run_status(run_dir: str | Path) -> RunStatus:
    """The progress of the run in ``run_dir`` (ScenarioError when it is not a run directory)."""
    run_dir = Path(run_dir)
    meta = load_meta(run_dir)
    _check_run_meta(run_dir, meta)
    _check_run_files(run_dir)
    journal = run_dir / JOURNAL_NAME
    records = list(read_journal(journal).records)
    points = int(meta.get("points", 0))
    settled = [r for r in records if r.status in TERMINAL_STATUSES]
    latest = latest_by_key(records)  # every (point, polarization) measurement
    done = sum(r.status in TERMINAL_STATUSES for r in latest.values())
    lab_elapsed_s = max((r.lab_time_s for r in records), default=0.0)
    left = max(points - done, 0)
    lab_left = lab_elapsed_s / done * left if done else None
    wall_rate = _wall_per_point_s(settled)
    # The journal's lock is asked only when the directory's is free (a process of a version
    # that locked only its journal): a probe never contends with a session's journal.
    running = held_by_another_process(run_dir) or _locked_by_another_process(journal)
    exit_record = last_exit(meta)
    exit_status = None if exit_record is None else exit_record.get("status")
    if exit_status == "running" and not running:
        exit_status = "killed"
    return RunStatus(
        run_dir=run_dir, scenario=str(meta.get("scenario", "?")), points=points, settled=done,
        measured=sum(r.valid for r in latest.values()),
        faults=tuple(r for r in records if r.status == "fault"),
        last=records[-1] if records else None,
        running=running, sessions=len(meta.get("sessions") or ()), exit_status=exit_status,
        exit_code=None if exit_record is None else exit_record.get("exit_code"),
        finished=RunLayout(run_dir).metrics.exists() and left == 0,
        lab_elapsed_s=lab_elapsed_s, lab_left_s=lab_left,
        wall_left_s=None if wall_rate is None else wall_rate * left)
