"""The run directory's append-only journal: one fsync'd JSON line per grid point, resume.

A run directory holds ``scenario.toml`` (exact copy of the scenario text), ``meta.json`` and
``journal.jsonl``. Each :class:`~raptar_twin.records.PointRecord` is written as one line with a
single ``write`` and then flushed and ``fsync``'d, so a crash can at worst leave one torn *last*
line, which :meth:`Journal.resume` drops. Whole files go through :mod:`raptar_twin.files`.

Reading checks what a hand edit or a stray paste would break, each refusal naming the line and
the field: the checksum each line carries (layout version 2; version 1 journals predate it), the
coordinates against the grid point the index names (the grid of the run's scenario copy; an
index past it, with ``[grid.refine]``, against the refinement lattice), and
that only a ``"fault"`` record is followed by another record for its measurement, the
(index, polarization) pair (what resume does), and that the polarization is one the run's grid
measures.
Blank lines are skipped. The writer refuses the same second record: what it writes, the reader
accepts.

A line whose ``kind`` is ``"tie"`` is a :class:`~raptar_twin.records.TieRecord` (the DUT's
health at the tie point), kept apart from the point records (``JournalContents.ties``). A bad
tie re-queues measurements already settled: at its line the reader adds, for each, a ``"fault"``
record (``records.requeued_fault``), so the measurement is unsettled again, may be followed by
another record, and is measured again, by the running scan or a resume. A journal without tie
lines reads exactly as before.
"""

from __future__ import annotations

import fcntl
import io
import json
import os
import stat
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

from raptar_twin.errors import ScenarioError
from raptar_twin.files import (
    STORAGE_ERRNOS,
    file_kind,
    fsync_dir,
    storage_error,
    write_all,
    write_json_atomic,
    write_text_atomic,
)
from raptar_twin.input_files import read_input_bytes
from raptar_twin.records import (
    CHECKSUM_FIELD,
    TERMINAL_STATUSES,
    TIE_KIND,
    PointRecord,
    TieRecord,
    done_indices,
    done_keys,
    latest_by_key,
    point_key,
    point_label,
    requeued_fault,
    verify_checksum,
)
from raptar_twin.run_layout import RunLayout
from raptar_twin.scenario.loader import MAX_SCENARIO_BYTES
from raptar_twin.scenario.spec import scenario_text_hash

if TYPE_CHECKING:
    from raptar_twin.scenario.grid import ScanPoint
    from raptar_twin.scenario.grid_spec import GridSpec

# The run directory's names live in RunLayout; these aliases serve modules that still import
# them from here.
JOURNAL_NAME = RunLayout.JOURNAL
META_NAME = RunLayout.META
SCENARIO_NAME = RunLayout.SCENARIO
SCAN_CSV_NAME = RunLayout.SCAN_CSV
#: Bumped when the record layout changes incompatibly; stored in meta.json. 2: every line
#: carries its checksum (``records.CHECKSUM_FIELD``).
JOURNAL_SCHEMA_VERSION = 2
#: Layouts this version reads (report, compare); only the current one is resumed (appended to).
READABLE_JOURNAL_SCHEMA_VERSIONS: frozenset[int] = frozenset({1, 2})
#: The largest journal read: a 100,000-measurement grid journals about 1 kB per record, with
#: room for its fault records; a larger file is no journal of this tool.
MAX_JOURNAL_BYTES = 1 << 29
#: meta.json holds one entry per session: a few kB each.
MAX_META_BYTES = 64 << 20

# --------------------------------------------------------------------------------------------
# Reading journals


@dataclass(frozen=True)
class JournalContents:
    """A parsed journal. ``good_bytes`` is the length of the well-formed prefix; a torn last
    line (no newline, or not valid JSON) is reported in ``torn_tail`` and not parsed."""

    records: tuple[PointRecord, ...]
    good_bytes: int
    torn_tail: str | None
    ties: tuple[TieRecord, ...] = ()


def read_journal(path: str | os.PathLike[str], points: Sequence[ScanPoint] | None = None, *,
                 grid: GridSpec | None = None) -> JournalContents:
    """Parse ``journal.jsonl`` without modifying it, as part of its run directory.

    The layout is the one the ``meta.json`` beside it declares (none: the current one). Only
    the last line may be torn; a bad line anywhere else raises ScenarioError(path,
    "line N[.field]", problem), and so does a record that fails a check of the module doc.
    ``points``: the grid to check each record's index and coordinates against; ``grid``: the
    same from a grid spec, which also admits its ``[grid.refine]`` points; by default the grid
    of the run directory's scenario copy (unchecked when there is none).
    """
    path = Path(path)
    checks = _RecordChecks.of(path, points, grid)
    try:
        data = read_input_bytes(path, MAX_JOURNAL_BYTES, what="journal")
    except FileNotFoundError:
        data = b""
    records: list[PointRecord] = []
    ties: list[TieRecord] = []
    settled_at: dict[tuple[int, str], int] = {}  # (index, polarization) -> its terminal line
    pos = 0
    line_no = 0
    while pos < len(data):
        line_no += 1
        newline = data.find(b"\n", pos)
        if newline == -1:  # no trailing newline: the write was cut short
            return JournalContents(tuple(records), pos, data[pos:].decode("utf-8", "replace"),
                                   tuple(ties))
        raw = data[pos:newline]
        if not raw.strip():  # a blank line carries nothing (a hand edit, a concatenation)
            pos = newline + 1
            continue
        try:
            parsed = json.loads(raw.decode("utf-8"))
        except (UnicodeDecodeError, json.JSONDecodeError) as exc:
            if newline == len(data) - 1:  # newline-terminated garbage at the end: torn tail
                return JournalContents(tuple(records), pos, raw.decode("utf-8", "replace"),
                                       tuple(ties))
            raise ScenarioError(str(path), f"line {line_no}",
                                f"corrupt journal line (not the last line): {exc}") from None
        if isinstance(parsed, dict) and parsed.get("kind") == TIE_KIND:
            tie = _tie_line(path, parsed, line_no, records, settled_at)
            records.extend(requeue_faults(tie, records))
            for key in tie.requeued:
                del settled_at[key]
            ties.append(tie)
            pos = newline + 1
            continue
        record = checks.record(parsed, line_no)
        if record.scan_key in settled_at:
            raise ScenarioError(str(path), f"line {line_no}.index",
                                f"point {point_label(record.scan_key)} was already settled "
                                f"(line {settled_at[record.scan_key]}); only a fault record is "
                                "followed by another record for its point")
        if record.status in TERMINAL_STATUSES:
            settled_at[record.scan_key] = line_no
        records.append(record)
        pos = newline + 1
    return JournalContents(tuple(records), pos, None, tuple(ties))


def _tie_line(path: Path, parsed: dict, line_no: int, records: Sequence[PointRecord],
              settled_at: Mapping[tuple[int, str], int]) -> TieRecord:
    """The tie record of one line: where it says it sits, re-queueing only what is settled."""
    try:
        tie = TieRecord.from_dict(parsed, str(path))
    except ScenarioError as exc:
        raise ScenarioError(str(path), f"line {line_no}.{exc.field}", exc.problem) from None
    if tie.records_before != len(records):
        raise ScenarioError(str(path), f"line {line_no}.records_before",
                            f"is {tie.records_before}, but {len(records)} point records "
                            "precede the line")
    for key in tie.requeued:
        if key not in settled_at:
            raise ScenarioError(str(path), f"line {line_no}.requeued",
                                f"re-queues point {point_label(key)}, which is not settled")
    return tie


def requeue_faults(tie: TieRecord, records: Sequence[PointRecord]) -> list[PointRecord]:
    """The ``"fault"`` records a tie's re-queues stand for, after ``records`` (the point records
    before its line; each re-queued key's latest one is the measurement it supersedes)."""
    latest = latest_by_key(records)
    return [requeued_fault(latest[key], tie) for key in tie.requeued]


@dataclass(frozen=True)
class _RecordChecks:
    """What each journal line is checked against: the grid's coordinates by index, the
    refinement lattice, the grid's polarizations and whether a checksum is required."""

    path: Path
    expected: dict[int, tuple[float, float, float]] | None
    refined: _RefinedCheck | None
    polarizations: tuple[str, ...] | None
    require_checksum: bool

    @classmethod
    def of(cls, path: Path, points: Sequence[ScanPoint] | None,
           grid: GridSpec | None) -> _RecordChecks:
        require_checksum = _layout_version(path.parent) >= 2
        if points is None and grid is None:
            grid = _copy_grid(path.parent)
        if points is None and grid is not None:
            from raptar_twin.scenario.grid import scan_points

            points = scan_points(grid)
        expected = None if points is None else {
            p.index: point_key(p.phi_deg, p.theta_deg, p.radius_m) for p in points}
        refined = _RefinedCheck(grid, len(points)) if grid is not None and grid.refine else None
        return cls(path, expected, refined, None if grid is None else grid.polarizations,
                   require_checksum)

    def record(self, parsed: Any, line_no: int) -> PointRecord:
        """The record of one parsed line, every check passed (refusals name the line)."""
        try:
            # The checksum last: an edited coordinate is named by its field, not the digest.
            content = parsed
            if isinstance(parsed, dict):
                content = {k: v for k, v in parsed.items() if k != CHECKSUM_FIELD}
            record = PointRecord.from_dict(content, str(self.path))
            if self.refined is not None and record.index >= len(self.expected):
                self.refined.check(record)
            elif self.expected is not None:
                _check_grid_point(record, self.expected)
            if self.polarizations is not None and record.polarization not in self.polarizations:
                raise ScenarioError("<record>", "polarization", f"{record.polarization!r} is not "
                                    "measured by the run's grid (polarizations: "
                                    + ", ".join(self.polarizations) + ")")
            verify_checksum(parsed, record, str(self.path), required=self.require_checksum)
        except ScenarioError as exc:
            raise ScenarioError(str(self.path), f"line {line_no}.{exc.field}",
                                exc.problem) from None
        return record


class _RefinedCheck:
    """Points ``[grid.refine]`` added: indices n_base, n_base + 1, ... in turn (at most the
    budget), each on the grid's refinement lattice, each at its own coordinates."""

    def __init__(self, grid: GridSpec, n_base: int) -> None:
        from raptar_twin.scenario.grid import refinement_lattice

        assert grid.refine is not None
        self.n_base, self.budget = n_base, grid.refine.budget_points
        self.lattice = {point_key(c.phi_deg, c.theta_deg, c.radius_m)
                        for c in refinement_lattice(grid)}
        self.key_of: dict[int, tuple[float, float, float]] = {}

    def check(self, record: PointRecord) -> None:
        nxt = self.n_base + len(self.key_of)
        if record.index >= self.n_base + self.budget or record.index > nxt:
            raise ScenarioError("<record>", "index", f"{record.index} is neither a grid point "
                                f"(0..{self.n_base - 1}) nor the next added point ({nxt}, at "
                                f"most {self.n_base + self.budget - 1} with the refine budget)")
        key = self.key_of.get(record.index)
        if key is not None:
            if record.key != key:
                raise ScenarioError("<record>", "phi_deg", f"added point {record.index} was at "
                                    f"{key[:2]!r} (phi, theta) before, now {record.key[:2]!r}")
            return
        if record.key not in self.lattice:
            raise ScenarioError("<record>", "phi_deg", f"({record.phi_deg!r}, "
                                f"{record.theta_deg!r}, {record.radius_m!r}) is not on the "
                                "grid's refinement lattice (or is a base grid point)")
        if record.key in self.key_of.values():
            raise ScenarioError("<record>", "phi_deg", "an earlier added point has the same "
                                "coordinates")
        self.key_of[record.index] = record.key


def _copy_grid(run_dir: Path) -> GridSpec | None:
    """The grid of the run's scenario copy, once the copy is known to be the one meta.json was
    made from; None without a copy or a meta.json."""
    from raptar_twin.scenario.spec import parse_scenario

    copy = RunLayout(run_dir).scenario
    if not (copy.exists() and RunLayout(run_dir).meta.exists()):
        return None
    check_scenario_copy(run_dir, load_meta(run_dir).get("scenario_hash"))
    return parse_scenario(read_input_bytes(copy, MAX_SCENARIO_BYTES, what="scenario copy")
                          .decode("utf-8"), str(copy)).grid


def _layout_version(run_dir: Path) -> int:
    """journal_schema_version of the run in ``run_dir`` (meta.json or its key missing: the
    current one); one this version cannot read is refused."""
    if not RunLayout(run_dir).meta.exists():
        return JOURNAL_SCHEMA_VERSION
    version = load_meta(run_dir).get("journal_schema_version", JOURNAL_SCHEMA_VERSION)
    if not _readable(version):
        raise ScenarioError(str(RunLayout(run_dir).meta), "journal_schema_version",
                            f"is {version!r}, this version reads {_READABLE_TEXT}")
    return version


_READABLE_TEXT = ", ".join(str(v) for v in sorted(READABLE_JOURNAL_SCHEMA_VERSIONS))


def _readable(version: Any) -> bool:
    return (isinstance(version, int) and not isinstance(version, bool)
            and version in READABLE_JOURNAL_SCHEMA_VERSIONS)


def _check_grid_point(record: PointRecord,
                      expected: Mapping[int, tuple[float, float, float]]) -> None:
    """The record's coordinates are those of the grid point its index names (point_key)."""
    key = expected.get(record.index)
    if key is None:
        raise ScenarioError("<record>", "index", f"{record.index} is not a point of the run's "
                            f"grid (indices 0..{len(expected) - 1})")
    for name, got, want in zip(("phi_deg", "theta_deg", "radius_m"), record.key, key):
        if got != want:
            raise ScenarioError("<record>", name, f"{getattr(record, name)!r} is not grid point "
                                f"{record.index}'s {name} ({want!r})")


# --------------------------------------------------------------------------------------------
# Journal (writer)


@dataclass(frozen=True)
class ResumeState:
    """Result of :meth:`Journal.resume`: the open journal, what it already holds, what was done
    to it (a dropped torn tail is kept as text so the CLI can report it). ``done_keys``: the
    settled (index, polarization) measurements; ``done_indices``: the co-polar ones' indices."""

    journal: Journal
    records: tuple[PointRecord, ...]
    done_indices: frozenset[int]
    torn_tail: str | None
    dropped_bytes: int
    done_keys: frozenset[tuple[int, str]] = frozenset()
    ties: tuple[TieRecord, ...] = ()


class Journal:
    """Append-only, fsync'd journal of a run directory. Use as a context manager or close().

    Holds an exclusive advisory lock (flock) on journal.jsonl so two processes cannot append to
    the same run; the kernel releases it if the process dies (e.g. SIGKILL).
    """

    def __init__(self, run_dir: Path, fh: io.FileIO, records: Sequence[PointRecord],
                 ties: Sequence[TieRecord] = ()):
        self.run_dir = run_dir
        self.path = RunLayout(run_dir).journal
        self._fh = fh
        self._records: list[PointRecord] = list(records)
        self._ties: list[TieRecord] = list(ties)
        self._settled = set(done_keys(records))

    # -- construction --------------------------------------------------------------------

    @staticmethod
    def _open_locked(run_dir: Path) -> io.FileIO:
        """journal.jsonl for appending, locked, unbuffered (a failed write leaves nothing
        queued to be written later) and never through a link (a write would land elsewhere)."""
        path = RunLayout(run_dir).journal
        if os.path.lexists(path) and not stat.S_ISREG(mode := os.lstat(path).st_mode):
            raise ScenarioError(str(path), "-", f"is {file_kind(mode)}, not the run's journal "
                                "file (a run directory's files are its own)")
        fd = os.open(path, os.O_WRONLY | os.O_APPEND | os.O_CREAT | os.O_NOFOLLOW | os.O_CLOEXEC
                     | os.O_NONBLOCK, 0o666)
        fh = io.FileIO(fd, "ab", closefd=True)
        if not stat.S_ISREG(os.fstat(fd).st_mode):
            kind = file_kind(os.fstat(fd).st_mode)
            fh.close()
            raise ScenarioError(str(path), "-", f"is {kind}, not the run's journal file")
        os.set_blocking(fd, True)
        try:
            fcntl.flock(fh.fileno(), fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            fh.close()
            raise ScenarioError(str(run_dir), RunLayout.JOURNAL,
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
        check_new_run(run_dir)
        if scenario_text_hash(scenario_text) != scenario_hash:
            raise ScenarioError(str(RunLayout(run_dir).scenario), "scenario_hash",
                                "does not match the scenario text given")
        if "scenario_hash" in meta and meta["scenario_hash"] != scenario_hash:
            raise ScenarioError(str(RunLayout(run_dir).meta), "scenario_hash",
                                "meta carries a different scenario hash")
        run_dir.mkdir(parents=True, exist_ok=True)
        write_text_atomic(RunLayout(run_dir).scenario, scenario_text)
        full_meta = dict(meta)
        full_meta["scenario_hash"] = scenario_hash
        full_meta["journal_schema_version"] = JOURNAL_SCHEMA_VERSION
        write_json_atomic(RunLayout(run_dir).meta, full_meta)
        fh = cls._open_locked(run_dir)
        os.fsync(fh.fileno())
        fsync_dir(run_dir)
        return cls(run_dir, fh, ())

    @classmethod
    def resume(cls, run_dir: str | os.PathLike[str], scenario_hash: str) -> ResumeState:
        """Reopen a run for appending.

        Checks that meta.json (and the scenario.toml copy) belong to ``scenario_hash`` and
        that every record passes the reader's checks, drops a torn last line by truncating the
        file to the last good line, and returns the indices already settled (latest record
        terminal; "fault" points are retried).
        """
        run_dir = Path(run_dir)
        check_resumable(run_dir, scenario_hash)
        fh = cls._open_locked(run_dir)
        try:
            contents = read_journal(RunLayout(run_dir).journal)
            size = os.fstat(fh.fileno()).st_size
            dropped = size - contents.good_bytes
            if dropped:
                os.truncate(RunLayout(run_dir).journal, contents.good_bytes)
                os.fsync(fh.fileno())
        except BaseException:
            fh.close()
            raise
        journal = cls(run_dir, fh, contents.records, contents.ties)
        return ResumeState(journal=journal, records=contents.records,
                           done_indices=done_indices(contents.records),
                           torn_tail=contents.torn_tail, dropped_bytes=dropped,
                           done_keys=done_keys(contents.records), ties=contents.ties)

    # -- writing -------------------------------------------------------------------------

    @property
    def records(self) -> tuple[PointRecord, ...]:
        """Every record in the journal, in file order (including those read on resume)."""
        return tuple(self._records)

    @property
    def ties(self) -> tuple[TieRecord, ...]:
        """Every tie record in the journal, in file order."""
        return tuple(self._ties)

    def append(self, record: PointRecord) -> None:
        """Append one record as one line; returns only after the line is on disk (fsync)."""
        if record.scan_key in self._settled:  # the reader would refuse the journal from here on
            raise ValueError(f"{self.path}: point {point_label(record.scan_key)} is already "
                             "settled; only a fault record is followed by another record for "
                             "its point")
        self._write_line(record.to_json())
        self._records.append(record)
        if record.status in TERMINAL_STATUSES:
            self._settled.add(record.scan_key)

    def append_tie(self, tie: TieRecord) -> None:
        """Append one tie record as one line (fsync'd); its re-queues unsettle their
        measurements here as the reader does (a "fault" record for each at this line)."""
        if tie.records_before != len(self._records):
            raise ValueError(f"{self.path}: tie {tie.number} says {tie.records_before} records "
                             f"precede it, the journal holds {len(self._records)}")
        unsettled = [k for k in tie.requeued if k not in self._settled]
        if unsettled:
            raise ValueError(f"{self.path}: tie {tie.number} re-queues point "
                             f"{point_label(unsettled[0])}, which is not settled")
        self._write_line(tie.to_json())
        self._records.extend(requeue_faults(tie, self._records))
        self._settled.difference_update(tie.requeued)
        self._ties.append(tie)

    def _write_line(self, text: str) -> None:
        if self._fh.closed:
            raise ValueError(f"{self.path}: journal is closed")
        try:
            # One line, all of it: a write cut short (a full disk) leaves a torn last line,
            # which resume drops.
            write_all(self._fh.fileno(), (text + "\n").encode("utf-8"))
            os.fsync(self._fh.fileno())
        except OSError as exc:
            if exc.errno in STORAGE_ERRNOS:
                raise storage_error(self.path, exc) from None
            raise

    def update_meta(self, updates: Mapping[str, Any]) -> dict[str, Any]:
        """Merge ``updates`` into meta.json (atomically); the scenario hash cannot change."""
        meta = load_meta(self.run_dir)
        if "scenario_hash" in updates and updates["scenario_hash"] != meta["scenario_hash"]:
            raise ScenarioError(str(RunLayout(self.run_dir).meta), "scenario_hash",
                                "cannot be changed")
        meta.update(updates)
        write_json_atomic(RunLayout(self.run_dir).meta, meta)
        return meta

    def close(self) -> None:
        if not self._fh.closed:
            self._fh.close()  # also releases the flock

    def __enter__(self) -> Journal:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def check_new_run(run_dir: str | os.PathLike[str]) -> None:
    """Refuse (before anything is written) a new run into a directory that holds one."""
    run_dir = Path(run_dir)
    if RunLayout(run_dir).journal.exists() or RunLayout(run_dir).meta.exists():
        raise ScenarioError(str(run_dir), RunLayout.JOURNAL,
                            "run directory already holds a run; resume it or pick a new "
                            "run directory")


def check_resumable(run_dir: str | os.PathLike[str], scenario_hash: str) -> dict[str, Any]:
    """Refuse (before anything is written) to resume a run of another scenario, of another
    journal version, with a tampered scenario copy or journal, or that another process is
    writing. Returns its meta."""
    run_dir = Path(run_dir)
    meta_path = RunLayout(run_dir).meta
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
                            f"is {version!r}, this version appends only to version "
                            f"{JOURNAL_SCHEMA_VERSION} journals (report and compare read "
                            f"versions {_READABLE_TEXT}); start a new run")
    check_scenario_copy(run_dir, stored)
    check_not_in_use(run_dir)
    read_journal(RunLayout(run_dir).journal)
    return meta


def check_scenario_copy(run_dir: str | os.PathLike[str], scenario_hash: str | None) -> None:
    """The run directory's scenario.toml is the text meta.json was made from."""
    scenario_copy = RunLayout(run_dir).scenario
    if not scenario_copy.exists():
        return
    try:
        copy_hash = scenario_text_hash(read_input_bytes(
            scenario_copy, MAX_SCENARIO_BYTES, what="scenario copy").decode("utf-8"))
    except UnicodeDecodeError:
        copy_hash = None
    if copy_hash != scenario_hash:
        raise ScenarioError(str(scenario_copy), "scenario_hash",
                            "the scenario copy does not match meta.json")


def check_not_in_use(run_dir: str | os.PathLike[str]) -> None:
    """No other process holds the journal's lock (a run in progress)."""
    path = RunLayout(run_dir).journal
    if not path.exists():
        return
    # Non-blocking: a FIFO in the journal's place must not hang the check (the read refuses it).
    fd = os.open(path, os.O_RDONLY | os.O_NONBLOCK | os.O_CLOEXEC)
    try:
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            raise ScenarioError(str(run_dir), RunLayout.JOURNAL,
                                "in use by another running raptar-twin process") from None
        fcntl.flock(fd, fcntl.LOCK_UN)
    finally:
        os.close(fd)


def load_meta(run_dir: str | os.PathLike[str]) -> dict[str, Any]:
    """Read meta.json of a run directory (ScenarioError if missing or malformed)."""
    path = RunLayout(run_dir).meta
    if not path.exists():
        raise ScenarioError(str(path), "-", "missing; not a raptar-twin run directory")
    try:
        meta = json.loads(read_input_bytes(path, MAX_META_BYTES, what="meta.json")
                          .decode("utf-8"))
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise ScenarioError(str(path), "-", f"invalid JSON: {exc}") from None
    if not isinstance(meta, dict):
        raise ScenarioError(str(path), "-", "expected a JSON object")
    return meta
