"""Atomic, pose-indexed scan journal: one JSON line per grid point, resume, completeness, exports.

A run directory holds ``scenario.toml`` (exact copy of the scenario text), ``meta.json`` and
``journal.jsonl``. Each :class:`PointRecord` is written as one line with a single ``write`` and
then flushed and ``fsync``'d, so a crash can at worst leave one torn *last* line, which
:meth:`Journal.resume` drops. Small whole files (meta.json, scan.csv, metrics.json, report.md)
go through :func:`write_bytes_atomic` (temp name in the same directory + ``os.replace``).

Duplicate indices (policy). Reading a journal, the **last record for an index wins**
(:func:`latest_by_index`). A ``"fault"`` record is *not terminal*: the robot stopped before the
measurement, so resume retries that point and the retry supersedes the fault record; this is the
only legitimate way an index appears twice. Two *terminal* records (measured / invalid /
unreachable) for the same index should never happen; the journal does not refuse them (it is a
log, not a judge) but :func:`check_completeness` reports them in ``duplicated`` and the run is
then not complete.

Determinism: two runs with the same seed must produce byte-identical journals except for
``wall_time_utc`` (see :data:`WALL_CLOCK_FIELDS` and :meth:`PointRecord.deterministic_dict`).
Serialization is therefore canonical: fixed field order, Python floats (shortest repr), no NaN.

Backend-free by design: standard library only.
"""

from __future__ import annotations

import csv
import dataclasses
import fcntl
import hashlib
import io
import json
import math
import os
import secrets
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from datetime import datetime, timezone
from pathlib import Path
from typing import Any

from raptar_twin.errors import ScenarioError

#: Record statuses. "measured": acquired and passed the validity check; "invalid": acquired
#: but failed it (power out of the link-budget bounds, malformed trace); "unreachable": IK or
#: planning failed, nothing was acquired; "fault": robot/instrument stopped at this point.
STATUSES: tuple[str, ...] = ("measured", "invalid", "unreachable", "fault")
#: Statuses that settle a point for good; a "fault" point is retried on resume.
TERMINAL_STATUSES: frozenset[str] = frozenset({"measured", "invalid", "unreachable"})
#: Fields that may differ between two runs with the same seed (planning_ms is compute time).
WALL_CLOCK_FIELDS: tuple[str, ...] = ("wall_time_utc", "planning_ms")

JOURNAL_NAME = "journal.jsonl"
META_NAME = "meta.json"
SCENARIO_NAME = "scenario.toml"
SCAN_CSV_NAME = "scan.csv"
#: Bumped when the record layout changes incompatibly; stored in meta.json.
JOURNAL_SCHEMA_VERSION = 1

# Rounding used to match points by coordinates (reference files, cross-run checks):
# 1e-3 deg and 1e-5 m are far below any grid step and far above float noise.
KEY_ANGLE_DECIMALS = 3
KEY_RADIUS_DECIMALS = 5

_Q_LEN = 7
_POS_LEN = 3


def utc_now_iso() -> str:
    """Current UTC time as ISO 8601 with milliseconds, for ``PointRecord.wall_time_utc``."""
    return datetime.now(timezone.utc).isoformat(timespec="milliseconds")


def scenario_hash(text: str) -> str:
    """SHA-256 (hex) of the exact scenario file text (UTF-8, no newline normalization)."""
    return _sha256_text(text)


def _sha256_text(text: str) -> str:
    # Separate name: Journal.create/resume take a parameter called ``scenario_hash``.
    return hashlib.sha256(text.encode("utf-8")).hexdigest()


def point_key(phi_deg: float, theta_deg: float, radius_m: float) -> tuple[float, float, float]:
    """Canonical coordinate key: phi wrapped into [0, 360), all rounded (see KEY_* decimals).

    The pole (theta = 0) is *not* collapsed: different phi there mean different probe roll.
    """
    phi = round(float(phi_deg) % 360.0, KEY_ANGLE_DECIMALS)
    if phi >= 360.0:  # e.g. -1e-12 % 360 rounds up to 360.0
        phi -= 360.0
    phi += 0.0  # turn -0.0 into 0.0 so the key prints canonically
    theta = round(float(theta_deg), KEY_ANGLE_DECIMALS) + 0.0
    radius = round(float(radius_m), KEY_RADIUS_DECIMALS) + 0.0
    return (phi, theta, radius)


# --------------------------------------------------------------------------------------------
# Record


def _native(value: Any) -> Any:
    """numpy scalars -> Python scalars (json and canonical repr need the builtins)."""
    item = getattr(value, "item", None)
    if item is not None and not isinstance(value, (list, tuple, str, bytes)):
        try:
            return item()
        except (TypeError, ValueError):
            return value
    return value


def _as_float(name: str, value: Any, *, allow_none: bool = False) -> float | None:
    value = _native(value)
    if value is None:
        if allow_none:
            return None
        raise ValueError(f"{name}: required, got None")
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ValueError(f"{name}: expected a number, got {value!r}")
    out = float(value)
    if not math.isfinite(out):
        raise ValueError(f"{name}: must be finite, got {out!r}")
    return out


def _as_bool(name: str, value: Any) -> bool:
    value = _native(value)
    if not isinstance(value, bool):
        raise ValueError(f"{name}: expected true/false, got {value!r}")
    return value


def _as_vector(name: str, value: Any, length: int) -> tuple[float, ...] | None:
    if value is None:
        return None
    try:
        items = list(value)
    except TypeError:
        raise ValueError(f"{name}: expected a list of {length} numbers, got {value!r}") from None
    if len(items) != length:
        raise ValueError(f"{name}: expected {length} numbers, got {len(items)}")
    return tuple(_as_float(f"{name}[{i}]", v) for i, v in enumerate(items))  # type: ignore[misc]


@dataclass(frozen=True)
class PointRecord:
    """What happened at one grid point; one journal line.

    Units are in the names. ``lab_time_s`` is the lab timeline (simulated clock on the twin,
    wall clock on hardware) at acquisition; ``motion_s/settle_s/dwell_s/acquire_s`` are the lab
    durations of the phases for this point; ``planning_ms`` is planner compute time.
    ``q_rad`` is the executed joint configuration (7), ``probe_position_true_m`` the true
    aperture position (3, world frame) after settling, when known. ``noise_floor_dbm`` is the
    analyzer's noise-floor estimate for this acquisition, when known (used for SNR).
    ``valid`` is True exactly when ``status == "measured"`` (kept explicit for readers).
    Vectors are stored as tuples (hashable); JSON writes them as lists.
    """

    index: int
    phi_deg: float
    theta_deg: float
    radius_m: float
    status: str
    power_dbm: float | None = None
    reason: str | None = None
    valid: bool = False
    lab_time_s: float = 0.0
    wall_time_utc: str = ""
    motion_s: float = 0.0
    settle_s: float = 0.0
    dwell_s: float = 0.0
    acquire_s: float = 0.0
    planning_ms: float = 0.0
    planner: str = ""
    path_length_rad: float = 0.0
    home_fallback: bool = False
    q_rad: tuple[float, ...] | None = None
    probe_position_true_m: tuple[float, ...] | None = None
    noise_floor_dbm: float | None = None

    def __post_init__(self) -> None:
        set_ = object.__setattr__
        index = _native(self.index)
        if isinstance(index, bool) or not isinstance(index, int) or index < 0:
            raise ValueError(f"index: expected an integer >= 0, got {self.index!r}")
        set_(self, "index", int(index))
        for name in ("phi_deg", "theta_deg", "radius_m", "lab_time_s", "motion_s", "settle_s",
                     "dwell_s", "acquire_s", "planning_ms", "path_length_rad"):
            set_(self, name, _as_float(name, getattr(self, name)))
        for name in ("power_dbm", "noise_floor_dbm"):
            set_(self, name, _as_float(name, getattr(self, name), allow_none=True))
        for name in ("valid", "home_fallback"):
            set_(self, name, _as_bool(name, getattr(self, name)))
        set_(self, "q_rad", _as_vector("q_rad", self.q_rad, _Q_LEN))
        set_(self, "probe_position_true_m",
             _as_vector("probe_position_true_m", self.probe_position_true_m, _POS_LEN))
        if self.status not in STATUSES:
            raise ValueError(f"status: unknown {self.status!r}; valid choices: "
                             + ", ".join(STATUSES))
        if not 0.0 <= self.theta_deg <= 180.0:
            raise ValueError(f"theta_deg: must be in [0, 180], got {self.theta_deg}")
        if self.radius_m <= 0.0:
            raise ValueError(f"radius_m: must be > 0, got {self.radius_m}")
        for name in ("motion_s", "settle_s", "dwell_s", "acquire_s", "planning_ms",
                     "path_length_rad"):
            if getattr(self, name) < 0.0:
                raise ValueError(f"{name}: must be >= 0, got {getattr(self, name)}")
        if self.valid != (self.status == "measured"):
            raise ValueError(f"valid: must be {self.status == 'measured'} for status "
                             f"{self.status!r}")
        if self.status == "measured" and self.power_dbm is None:
            raise ValueError("power_dbm: required for status 'measured'")
        if self.status != "measured" and not self.reason:
            raise ValueError(f"reason: required for status {self.status!r}")
        for name in ("reason", "wall_time_utc", "planner"):
            value = getattr(self, name)
            if value is not None and not isinstance(value, str):
                raise ValueError(f"{name}: expected a string, got {value!r}")

    # -- serialization -------------------------------------------------------------------

    @property
    def key(self) -> tuple[float, float, float]:
        """Canonical (phi_deg, theta_deg, radius_m) key, see :func:`point_key`."""
        return point_key(self.phi_deg, self.theta_deg, self.radius_m)

    def to_dict(self) -> dict[str, Any]:
        """Plain JSON-ready dict in field order (tuples become lists)."""
        out: dict[str, Any] = {}
        for f in dataclasses.fields(self):
            value = getattr(self, f.name)
            out[f.name] = list(value) if isinstance(value, tuple) else value
        return out

    def deterministic_dict(self) -> dict[str, Any]:
        """:meth:`to_dict` without the wall-clock fields (for same-seed comparisons)."""
        out = self.to_dict()
        for name in WALL_CLOCK_FIELDS:
            out.pop(name, None)
        return out

    def to_json(self) -> str:
        """One canonical JSON line (no trailing newline; strict JSON, no NaN)."""
        return json.dumps(self.to_dict(), separators=(",", ":"), allow_nan=False,
                          ensure_ascii=False)

    @classmethod
    def from_dict(cls, data: Mapping[str, Any], source: str = "<record>") -> PointRecord:
        """Build from a dict; any problem raises ScenarioError(source, field, problem)."""
        if not isinstance(data, Mapping):
            raise ScenarioError(source, "record", f"expected a JSON object, got {data!r}")
        names = [f.name for f in dataclasses.fields(cls)]
        unknown = sorted(set(data) - set(names))
        if unknown:
            raise ScenarioError(source, unknown[0],
                                "unknown record field; valid fields: " + ", ".join(names))
        for required in ("index", "phi_deg", "theta_deg", "radius_m", "status"):
            if required not in data:
                raise ScenarioError(source, required, "missing required field")
        try:
            return cls(**dict(data))
        except ValueError as exc:
            name, _, problem = str(exc).partition(": ")
            raise ScenarioError(source, name, problem or str(exc)) from None
        except TypeError as exc:
            raise ScenarioError(source, "record", str(exc)) from None

    @classmethod
    def from_json(cls, text: str, source: str = "<json>") -> PointRecord:
        """Parse one journal line; errors raise ScenarioError(source, field, problem)."""
        try:
            data = json.loads(text)
        except json.JSONDecodeError as exc:
            raise ScenarioError(source, "record", f"invalid JSON: {exc.msg} at column "
                                f"{exc.colno}") from None
        return cls.from_dict(data, source)


def latest_by_index(records: Iterable[PointRecord]) -> dict[int, PointRecord]:
    """Effective record per index: the last one in journal order wins (see module doc)."""
    out: dict[int, PointRecord] = {}
    for record in records:
        out[record.index] = record
    return out


# --------------------------------------------------------------------------------------------
# Atomic file helpers


def _fsync_dir(directory: Path) -> None:
    """Make a rename/create in ``directory`` durable (no-op where unsupported)."""
    try:
        fd = os.open(directory, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


def write_bytes_atomic(path: str | os.PathLike[str], data: bytes) -> Path:
    """Write ``data`` to a temp file next to ``path``, fsync it, then ``os.replace`` it."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    # Not mkstemp: its 0600 mode would stick after the rename; open() honours the umask.
    tmp = path.parent / f".{path.name}.{os.getpid()}.{secrets.token_hex(4)}.tmp"
    try:
        with open(tmp, "xb") as fh:
            fh.write(data)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException:
        try:
            os.unlink(tmp)
        except FileNotFoundError:
            pass
        raise
    _fsync_dir(path.parent)
    return path


def write_text_atomic(path: str | os.PathLike[str], text: str) -> Path:
    """UTF-8 text through :func:`write_bytes_atomic` (no newline translation)."""
    return write_bytes_atomic(path, text.encode("utf-8"))


def write_json_atomic(path: str | os.PathLike[str], obj: Any) -> Path:
    """Pretty, key-sorted, strict JSON (NaN refused) through :func:`write_bytes_atomic`."""
    text = json.dumps(obj, indent=2, sort_keys=True, allow_nan=False, ensure_ascii=False)
    return write_text_atomic(path, text + "\n")


# --------------------------------------------------------------------------------------------
# Reading journals


@dataclass(frozen=True)
class JournalContents:
    """A parsed journal. ``good_bytes`` is the length of the well-formed prefix; a torn last
    line (no newline, or not valid JSON) is reported in ``torn_tail`` and not parsed."""

    records: tuple[PointRecord, ...]
    good_bytes: int
    torn_tail: str | None


def read_journal(path: str | os.PathLike[str]) -> JournalContents:
    """Parse ``journal.jsonl`` without modifying it.

    Only the last line may be torn; a bad line anywhere else is corruption and raises
    ScenarioError(path, "line N...", problem).
    """
    path = Path(path)
    data = path.read_bytes() if path.exists() else b""
    records: list[PointRecord] = []
    pos = 0
    line_no = 0
    while pos < len(data):
        line_no += 1
        newline = data.find(b"\n", pos)
        if newline == -1:  # no trailing newline: the write was cut short
            return JournalContents(tuple(records), pos, data[pos:].decode("utf-8", "replace"))
        raw = data[pos:newline]
        is_last = newline == len(data) - 1
        try:
            text = raw.decode("utf-8")
            json.loads(text)
        except (UnicodeDecodeError, json.JSONDecodeError) as exc:
            if is_last:  # newline-terminated garbage at the end: still a torn tail
                return JournalContents(tuple(records), pos, raw.decode("utf-8", "replace"))
            raise ScenarioError(str(path), f"line {line_no}",
                                f"corrupt journal line (not the last line): {exc}") from None
        try:
            records.append(PointRecord.from_json(text, str(path)))
        except ScenarioError as exc:
            raise ScenarioError(str(path), f"line {line_no}.{exc.field}", exc.problem) from None
        pos = newline + 1
    return JournalContents(tuple(records), pos, None)


# --------------------------------------------------------------------------------------------
# Journal (writer)


@dataclass(frozen=True)
class ResumeState:
    """Result of :meth:`Journal.resume`: the open journal, what it already holds, what was done
    to it (a dropped torn tail is kept as text so the CLI can report it)."""

    journal: Journal
    records: tuple[PointRecord, ...]
    done_indices: frozenset[int]
    torn_tail: str | None
    dropped_bytes: int


class Journal:
    """Append-only, fsync'd journal of a run directory. Use as a context manager or close().

    Holds an exclusive advisory lock (flock) on journal.jsonl so two processes cannot append to
    the same run; the kernel releases it if the process dies (e.g. SIGKILL).
    """

    def __init__(self, run_dir: Path, fh: io.BufferedWriter, records: Sequence[PointRecord]):
        self.run_dir = run_dir
        self.path = run_dir / JOURNAL_NAME
        self._fh = fh
        self._records: list[PointRecord] = list(records)

    # -- construction --------------------------------------------------------------------

    @staticmethod
    def _open_locked(run_dir: Path) -> io.BufferedWriter:
        fh = open(run_dir / JOURNAL_NAME, "ab")
        try:
            fcntl.flock(fh.fileno(), fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            fh.close()
            raise ScenarioError(str(run_dir), JOURNAL_NAME,
                                "in use by another running raptar-twin process") from None
        return fh

    @classmethod
    def create(cls, run_dir: str | os.PathLike[str], scenario_text: str, scenario_hash: str,
               meta: Mapping[str, Any]) -> Journal:
        """Start a new run: write scenario.toml and meta.json (atomically), open the journal.

        ``meta`` gets ``scenario_hash`` and ``journal_schema_version`` added. Refuses a
        directory that already holds a journal (resume it instead).
        """
        run_dir = Path(run_dir)
        if (run_dir / JOURNAL_NAME).exists() or (run_dir / META_NAME).exists():
            raise ScenarioError(str(run_dir), JOURNAL_NAME,
                                "run directory already holds a run; resume it or pick a new "
                                "--out")
        if _sha256_text(scenario_text) != scenario_hash:
            raise ScenarioError(str(run_dir / SCENARIO_NAME), "scenario_hash",
                                "does not match the scenario text given")
        if "scenario_hash" in meta and meta["scenario_hash"] != scenario_hash:
            raise ScenarioError(str(run_dir / META_NAME), "scenario_hash",
                                "meta carries a different scenario hash")
        run_dir.mkdir(parents=True, exist_ok=True)
        write_text_atomic(run_dir / SCENARIO_NAME, scenario_text)
        full_meta = dict(meta)
        full_meta["scenario_hash"] = scenario_hash
        full_meta["journal_schema_version"] = JOURNAL_SCHEMA_VERSION
        write_json_atomic(run_dir / META_NAME, full_meta)
        fh = cls._open_locked(run_dir)
        os.fsync(fh.fileno())
        _fsync_dir(run_dir)
        return cls(run_dir, fh, ())

    @classmethod
    def resume(cls, run_dir: str | os.PathLike[str], scenario_hash: str) -> ResumeState:
        """Reopen a run for appending.

        Checks that meta.json (and the scenario.toml copy) belong to ``scenario_hash``, drops a
        torn last line by truncating the file to the last good line, and returns the indices
        already settled (latest record terminal; "fault" points are retried).
        """
        run_dir = Path(run_dir)
        meta_path = run_dir / META_NAME
        meta = load_meta(run_dir)
        stored = meta.get("scenario_hash")
        if stored != scenario_hash:
            raise ScenarioError(str(meta_path), "scenario_hash",
                                f"run was made from scenario {str(stored)[:12]}..., this "
                                f"scenario is {scenario_hash[:12]}...; resume with the "
                                "original scenario or start a new run")
        version = meta.get("journal_schema_version", JOURNAL_SCHEMA_VERSION)
        if version != JOURNAL_SCHEMA_VERSION:
            raise ScenarioError(str(meta_path), "journal_schema_version",
                                f"is {version!r}, this version reads "
                                f"{JOURNAL_SCHEMA_VERSION}")
        scenario_copy = run_dir / SCENARIO_NAME
        if scenario_copy.exists():
            copy_hash = _sha256_text(scenario_copy.read_bytes().decode("utf-8"))
            if copy_hash != stored:
                raise ScenarioError(str(scenario_copy), "scenario_hash",
                                    "the scenario copy does not match meta.json")
        fh = cls._open_locked(run_dir)
        try:
            contents = read_journal(run_dir / JOURNAL_NAME)
            size = os.fstat(fh.fileno()).st_size
            dropped = size - contents.good_bytes
            if dropped:
                os.truncate(run_dir / JOURNAL_NAME, contents.good_bytes)
                os.fsync(fh.fileno())
        except BaseException:
            fh.close()
            raise
        journal = cls(run_dir, fh, contents.records)
        return ResumeState(journal=journal, records=contents.records,
                           done_indices=done_indices(contents.records),
                           torn_tail=contents.torn_tail, dropped_bytes=dropped)

    # -- writing -------------------------------------------------------------------------

    @property
    def records(self) -> tuple[PointRecord, ...]:
        """Every record in the journal, in file order (including those read on resume)."""
        return tuple(self._records)

    def append(self, record: PointRecord) -> None:
        """Append one record as one line; returns only after the line is on disk (fsync)."""
        if self._fh.closed:
            raise ValueError(f"{self.path}: journal is closed")
        self._fh.write((record.to_json() + "\n").encode("utf-8"))
        self._fh.flush()
        os.fsync(self._fh.fileno())
        self._records.append(record)

    def update_meta(self, updates: Mapping[str, Any]) -> dict[str, Any]:
        """Merge ``updates`` into meta.json (atomically); the scenario hash cannot change."""
        meta = load_meta(self.run_dir)
        if "scenario_hash" in updates and updates["scenario_hash"] != meta["scenario_hash"]:
            raise ScenarioError(str(self.run_dir / META_NAME), "scenario_hash",
                                "cannot be changed")
        meta.update(updates)
        write_json_atomic(self.run_dir / META_NAME, meta)
        return meta

    def close(self) -> None:
        if not self._fh.closed:
            self._fh.close()  # also releases the flock

    def __enter__(self) -> Journal:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def load_meta(run_dir: str | os.PathLike[str]) -> dict[str, Any]:
    """Read meta.json of a run directory (ScenarioError if missing or malformed)."""
    path = Path(run_dir) / META_NAME
    if not path.exists():
        raise ScenarioError(str(path), "-", "missing; not a raptar-twin run directory")
    try:
        meta = json.loads(path.read_text(encoding="utf-8"))
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise ScenarioError(str(path), "-", f"invalid JSON: {exc}") from None
    if not isinstance(meta, dict):
        raise ScenarioError(str(path), "-", "expected a JSON object")
    return meta


def done_indices(records: Iterable[PointRecord]) -> frozenset[int]:
    """Indices whose latest record is terminal; these are skipped on resume."""
    return frozenset(i for i, r in latest_by_index(records).items()
                     if r.status in TERMINAL_STATUSES)


# --------------------------------------------------------------------------------------------
# Completeness


@dataclass(frozen=True)
class Completeness:
    """Journal check at the end of a run.

    ``missing``: expected indices with no terminal record (never reached, or last attempt was a
    fault). ``duplicated``: indices with more than one terminal record. ``invalid`` /
    ``unreachable``: indices whose effective record has that status. ``unexpected``: indices
    not in the expected set. ``complete``: every expected point has exactly one valid
    measurement and nothing else is wrong. ``accounted``: weaker — every expected point has
    exactly one terminal record (the journal itself is whole, some points may be bad).
    """

    expected: int
    missing: tuple[int, ...]
    duplicated: tuple[int, ...]
    invalid: tuple[int, ...]
    unreachable: tuple[int, ...] = ()
    unexpected: tuple[int, ...] = ()
    complete: bool = field(init=False)
    accounted: bool = field(init=False)

    def __post_init__(self) -> None:
        accounted = not (self.missing or self.duplicated or self.unexpected)
        object.__setattr__(self, "accounted", accounted)
        object.__setattr__(self, "complete",
                           accounted and not (self.invalid or self.unreachable))

    def summary(self) -> str:
        """One line for logs and report.md."""
        if self.complete:
            return f"complete: all {self.expected} points measured once and valid"
        parts = []
        for name in ("missing", "duplicated", "invalid", "unreachable", "unexpected"):
            values = getattr(self, name)
            if values:
                shown = ", ".join(str(v) for v in values[:10])
                more = f", ... (+{len(values) - 10})" if len(values) > 10 else ""
                parts.append(f"{len(values)} {name} [{shown}{more}]")
        return f"incomplete ({self.expected} expected): " + "; ".join(parts)

    def to_json_dict(self) -> dict[str, Any]:
        return {"expected": self.expected, "complete": self.complete,
                "accounted": self.accounted, "missing": list(self.missing),
                "duplicated": list(self.duplicated), "invalid": list(self.invalid),
                "unreachable": list(self.unreachable), "unexpected": list(self.unexpected)}


def check_completeness(records: Iterable[PointRecord],
                       expected_indices: Iterable[int]) -> Completeness:
    """Compare a journal against the expected point indices (see :class:`Completeness`)."""
    records = list(records)
    expected = frozenset(int(i) for i in expected_indices)
    terminal_counts: dict[int, int] = {}
    for r in records:
        if r.status in TERMINAL_STATUSES:
            terminal_counts[r.index] = terminal_counts.get(r.index, 0) + 1
    latest = latest_by_index(records)
    settled = {i for i, r in latest.items() if r.status in TERMINAL_STATUSES}
    return Completeness(
        expected=len(expected),
        missing=tuple(sorted(expected - settled)),
        duplicated=tuple(sorted(i for i, n in terminal_counts.items() if n > 1)),
        invalid=tuple(sorted(i for i, r in latest.items()
                             if r.status == "invalid" and i in expected)),
        unreachable=tuple(sorted(i for i, r in latest.items()
                                 if r.status == "unreachable" and i in expected)),
        unexpected=tuple(sorted(set(latest) - expected)),
    )


# --------------------------------------------------------------------------------------------
# Exports

#: scan.csv columns. The first four after ``index`` match the reference CSV format so a scan
#: can serve as another run's reference (rows without power are then rejected by the loader).
SCAN_CSV_COLUMNS: tuple[str, ...] = (
    "index", "phi_deg", "theta_deg", "radius_m", "power_dbm", "status", "valid", "reason",
    "lab_time_s", "wall_time_utc", "motion_s", "settle_s", "dwell_s", "acquire_s",
    "planning_ms", "planner", "path_length_rad", "home_fallback", "noise_floor_dbm",
    "probe_x_m", "probe_y_m", "probe_z_m",
    *(f"q{i}_rad" for i in range(1, _Q_LEN + 1)),
)


def _csv_cell(value: Any) -> str:
    if value is None:
        return ""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float):
        return repr(value)
    return str(value)


def export_scan_csv(records: Iterable[PointRecord], path: str | os.PathLike[str]) -> Path:
    """Write the effective record per index (sorted by index) as scan.csv, atomically."""
    buf = io.StringIO()
    writer = csv.writer(buf, lineterminator="\n")
    writer.writerow(SCAN_CSV_COLUMNS)
    for _, r in sorted(latest_by_index(records).items()):
        probe = r.probe_position_true_m or (None,) * _POS_LEN
        q = r.q_rad or (None,) * _Q_LEN
        row = [r.index, r.phi_deg, r.theta_deg, r.radius_m, r.power_dbm, r.status, r.valid,
               r.reason, r.lab_time_s, r.wall_time_utc, r.motion_s, r.settle_s, r.dwell_s,
               r.acquire_s, r.planning_ms, r.planner, r.path_length_rad, r.home_fallback,
               r.noise_floor_dbm, *probe, *q]
        writer.writerow([_csv_cell(v) for v in row])
    return write_text_atomic(path, buf.getvalue())


# --------------------------------------------------------------------------------------------
# Reference files

REFERENCE_COLUMNS: tuple[str, ...] = ("phi_deg", "theta_deg", "radius_m", "power_dbm")


def load_reference_csv(path: str | os.PathLike[str]) -> dict[tuple[float, float, float], float]:
    """Load a reference pattern CSV -> {point_key(phi, theta, r): power_dbm}.

    The header must contain ``phi_deg, theta_deg, radius_m, power_dbm`` (any order; extra
    columns are ignored). Every row needs finite numbers, theta in [0, 180], radius > 0, and no
    two rows may share a point key. Problems raise one-line
    ScenarioError(path, "row N.column", problem); N counts data rows from 1 (header excluded).
    """
    path = Path(path)
    name = str(path)
    try:
        text = path.read_text(encoding="utf-8-sig")
    except FileNotFoundError:
        raise ScenarioError(name, "-", "file not found") from None
    except UnicodeDecodeError as exc:
        raise ScenarioError(name, "-", f"not UTF-8 text: {exc.reason}") from None
    reader = csv.reader(io.StringIO(text))
    header = next(reader, None)
    if header is None:
        raise ScenarioError(name, "header", "file is empty; expected columns "
                            + ",".join(REFERENCE_COLUMNS))
    header = [h.strip() for h in header]
    duplicates = sorted({h for h in header if header.count(h) > 1})
    if duplicates:
        raise ScenarioError(name, "header", f"column {duplicates[0]!r} appears twice")
    for column in REFERENCE_COLUMNS:
        if column not in header:
            raise ScenarioError(name, "header", f"missing column {column!r}; found "
                                f"{','.join(header) or '(nothing)'}; required "
                                + ",".join(REFERENCE_COLUMNS))
    col = {c: header.index(c) for c in REFERENCE_COLUMNS}
    out: dict[tuple[float, float, float], float] = {}
    row_no = 0
    for row in reader:
        if not row or all(not cell.strip() for cell in row):
            continue  # blank lines (e.g. trailing) carry nothing
        row_no += 1
        if len(row) != len(header):
            raise ScenarioError(name, f"row {row_no}", f"has {len(row)} fields, header has "
                                f"{len(header)} (line {reader.line_num})")
        values: dict[str, float] = {}
        for column in REFERENCE_COLUMNS:
            cell = row[col[column]].strip()
            try:
                value = float(cell)
            except ValueError:
                raise ScenarioError(name, f"row {row_no}.{column}",
                                    f"expected a number, got {cell!r} (line "
                                    f"{reader.line_num})") from None
            if not math.isfinite(value):
                raise ScenarioError(name, f"row {row_no}.{column}",
                                    f"must be finite, got {cell!r} (line {reader.line_num})")
            values[column] = value
        if not 0.0 <= values["theta_deg"] <= 180.0:
            raise ScenarioError(name, f"row {row_no}.theta_deg",
                                f"must be in [0, 180], got {values['theta_deg']}")
        if values["radius_m"] <= 0.0:
            raise ScenarioError(name, f"row {row_no}.radius_m",
                                f"must be > 0, got {values['radius_m']}")
        key = point_key(values["phi_deg"], values["theta_deg"], values["radius_m"])
        if key in out:
            raise ScenarioError(name, f"row {row_no}", f"duplicate point phi={key[0]} "
                                f"theta={key[1]} r={key[2]}")
        out[key] = values["power_dbm"]
    if not out:
        raise ScenarioError(name, "row 1", "no data rows")
    return out
