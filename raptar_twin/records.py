"""What happened at each grid point: the record type every stage after the scan shares.

:class:`PointRecord` is one journal line; :func:`check_completeness` judges a set of records
against the expected grid. A measurement is keyed by (index, polarization)
(:attr:`PointRecord.scan_key`): a dual-polarization scan measures each grid point twice, with the
probe's E-field along e_theta and along e_phi. Duplicate keys: the **last record for a key wins**
(:func:`latest_by_key`; :func:`latest_by_index` is the same for one polarization); a ``"fault"``
record is not terminal (resume retries that measurement), which is the only legitimate way a key
appears twice. Two terminal records for one key are reported as ``duplicated`` and the run is
then not complete (a journal file holding them is refused on read, see
:mod:`raptar_twin.campaign.journal`).

:class:`TieRecord` is the journal's other line kind: one reading of the tie point (DUT health,
``[health]``). A bad tie re-queues measurements already settled; the journal stands for each
with a ``"fault"`` record (:func:`requeued_fault`) at the tie's line, so the key is unsettled
again, and completeness counts a key's terminal records from its last fault record on.

Serialization is canonical (fixed field order, shortest float repr, no NaN) so two runs with the
same seed give identical records except for :data:`WALL_CLOCK_FIELDS`. Each line ends with the
:data:`CHECKSUM_FIELD` member, a digest of the record's canonical JSON, so a hand edit of a
written line is detected on read. Standard library only.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import math
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field
from datetime import datetime, timezone
from typing import Any

from raptar_twin.errors import RecordFieldError, ScenarioError
from raptar_twin.record_fields import as_bool as _as_bool
from raptar_twin.record_fields import as_float as _as_float
from raptar_twin.record_fields import as_series as _as_series
from raptar_twin.record_fields import as_vector as _as_vector
from raptar_twin.record_fields import native as _native

#: Record statuses. "measured": acquired and passed the validity check; "invalid": acquired
#: but failed it (power out of the link-budget bounds, malformed trace); "unreachable": IK or
#: planning failed, nothing was acquired; "fault": robot/instrument stopped at this point.
STATUSES: tuple[str, ...] = ("measured", "invalid", "unreachable", "fault")
#: Statuses that settle a point for good; a "fault" point is retried on resume.
TERMINAL_STATUSES: frozenset[str] = frozenset({"measured", "invalid", "unreachable"})
#: Fields that may differ between two runs with the same seed (planning_ms is compute time).
WALL_CLOCK_FIELDS: tuple[str, ...] = ("wall_time_utc", "planning_ms")

# Rounding used to match points by coordinates (reference files, cross-run checks):
# 1e-3 deg and 1e-5 m are far below any grid step and far above float noise.
KEY_ANGLE_DECIMALS = 3
KEY_RADIUS_DECIMALS = 5

#: Member of a journal line holding :meth:`PointRecord.checksum`; not a record field (it is
#: derived from them), so it is in neither ``to_dict`` nor equality.
CHECKSUM_FIELD = "sha256"
# 64 bits catch any accidental edit; the digest is evidence of tampering, not a signature.
CHECKSUM_HEX_DIGITS = 16
_HEX_DIGITS = frozenset("0123456789abcdef")

#: The probe polarizations a scan can measure, by the probe E-field's direction on the sphere:
#: "theta" (along e_theta, the co-polar reading of every scan) and "phi" (the probe rolled 90
#: deg about its boresight).
POLARIZATIONS: tuple[str, ...] = ("theta", "phi")
CO_POLARIZATION = "theta"

#: Optional fields written only when they differ from their default (a record without them
#: serializes, and so checksums, exactly as before they existed: older journals stay readable
#: and compare equal).
OPTIONAL_FIELDS: tuple[str, ...] = ("dwell_increments_db", "polarization")
#: Most convergence increments a record keeps (the dwell rule's last consecutive reads).
MAX_DWELL_INCREMENTS = 1000

Q_LEN = 7  # joints of q_rad
POS_LEN = 3  # coordinates of probe_position_true_m

#: Received powers a file may hold (dBm): far below any analyzer's noise floor to far above
#: what its input survives. Journal readings and reference files are held to it.
PLAUSIBLE_POWER_DBM = (-250.0, 60.0)
#: The closed range of every numeric field (each element of a vector field), as the scenario
#: bounds its inputs: a journal line beyond them was not written by a scan, and its numbers
#: would overflow the statistics computed from them. Beyond the scenario's own limits
#: (radius <= 2 m, dwell <= 1 h, joints within the Panda's +-2.9 rad) by a wide margin.
RECORD_RANGES: dict[str, tuple[float, float]] = {
    "phi_deg": (-360.0, 720.0),
    "radius_m": (0.0, 10.0),
    "power_dbm": PLAUSIBLE_POWER_DBM,
    "noise_floor_dbm": PLAUSIBLE_POWER_DBM,
    "lab_time_s": (0.0, 1e9),  # about 30 years
    "motion_s": (0.0, 1e6),
    "settle_s": (0.0, 1e6),
    "dwell_s": (0.0, 1e6),
    "acquire_s": (0.0, 1e6),
    "planning_ms": (0.0, 1e9),
    "path_length_rad": (0.0, 1e4),
    "q_rad": (-2.0 * math.pi, 2.0 * math.pi),
    "probe_position_true_m": (-10.0, 10.0),
    "dwell_increments_db": (-400.0, 400.0),
}


def utc_now_iso() -> str:
    """Current UTC time as ISO 8601 with milliseconds, for ``PointRecord.wall_time_utc``."""
    return datetime.now(timezone.utc).isoformat(timespec="milliseconds")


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


def _check_ranges(record: PointRecord) -> None:
    for name, (low, high) in RECORD_RANGES.items():
        value = getattr(record, name)
        for item in (() if value is None else value if isinstance(value, tuple) else (value,)):
            if not low <= item <= high:
                raise RecordFieldError(name, f"{item!r} is outside [{low:g}, {high:g}]")


@dataclass(frozen=True)
class PointRecord:
    """What happened at one grid point; one journal line.

    Units are in the names. ``lab_time_s`` is the lab timeline (simulated clock on the twin,
    wall clock on hardware) at acquisition; ``motion_s/settle_s/dwell_s/acquire_s`` are the lab
    durations of the phases for this point; ``planning_ms`` is planner compute time.
    ``q_rad`` is the executed joint configuration (7), ``probe_position_true_m`` the true
    aperture position (3, world frame) after settling, when known. ``noise_floor_dbm`` is the
    analyzer's noise-floor estimate for this acquisition, when known (used for SNR).
    ``dwell_s`` is the dwell actually used; with a convergence-based dwell
    ``dwell_increments_db`` holds the growth of P_rx over its last trace reads (None: fixed dwell).
    ``valid`` is True exactly when ``status == "measured"`` (kept explicit for readers).
    ``polarization`` is the probe's E-field direction (:data:`POLARIZATIONS`).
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
    dwell_increments_db: tuple[float, ...] | None = None
    polarization: str = CO_POLARIZATION

    def __post_init__(self) -> None:
        set_ = object.__setattr__
        index = _native(self.index)
        if isinstance(index, bool) or not isinstance(index, int) or index < 0:
            raise RecordFieldError("index", f"expected an integer >= 0, got {self.index!r}")
        set_(self, "index", int(index))
        for name in ("phi_deg", "theta_deg", "radius_m", "lab_time_s", "motion_s", "settle_s",
                     "dwell_s", "acquire_s", "planning_ms", "path_length_rad"):
            set_(self, name, _as_float(name, getattr(self, name)))
        for name in ("power_dbm", "noise_floor_dbm"):
            set_(self, name, _as_float(name, getattr(self, name), allow_none=True))
        for name in ("valid", "home_fallback"):
            set_(self, name, _as_bool(name, getattr(self, name)))
        set_(self, "q_rad", _as_vector("q_rad", self.q_rad, Q_LEN))
        set_(self, "probe_position_true_m",
             _as_vector("probe_position_true_m", self.probe_position_true_m, POS_LEN))
        set_(self, "dwell_increments_db", _as_series("dwell_increments_db",
                                                     self.dwell_increments_db,
                                                     MAX_DWELL_INCREMENTS))
        if self.polarization not in POLARIZATIONS:
            raise RecordFieldError("polarization", f"unknown {self.polarization!r}; valid choices: "
                             + ", ".join(POLARIZATIONS))
        if self.status not in STATUSES:
            raise RecordFieldError("status", f"unknown {self.status!r}; valid choices: "
                             + ", ".join(STATUSES))
        if not 0.0 <= self.theta_deg <= 180.0:
            raise RecordFieldError("theta_deg", f"must be in [0, 180], got {self.theta_deg}")
        if self.radius_m <= 0.0:
            raise RecordFieldError("radius_m", f"must be > 0, got {self.radius_m}")
        for name in ("motion_s", "settle_s", "dwell_s", "acquire_s", "planning_ms",
                     "path_length_rad"):
            if getattr(self, name) < 0.0:
                raise RecordFieldError(name, f"must be >= 0, got {getattr(self, name)}")
        _check_ranges(self)
        if self.valid != (self.status == "measured"):
            raise RecordFieldError("valid", f"must be {self.status == 'measured'} for status "
                             f"{self.status!r}")
        if self.status == "measured" and self.power_dbm is None:
            raise RecordFieldError("power_dbm", "required for status 'measured'")
        if self.status != "measured" and not self.reason:
            raise RecordFieldError("reason", f"required for status {self.status!r}")
        for name in ("reason", "wall_time_utc", "planner"):
            value = getattr(self, name)
            if value is not None and not isinstance(value, str):
                raise RecordFieldError(name, f"expected a string, got {value!r}")

    # -- serialization -------------------------------------------------------------------

    @property
    def key(self) -> tuple[float, float, float]:
        """Canonical (phi_deg, theta_deg, radius_m) key, see :func:`point_key`."""
        return point_key(self.phi_deg, self.theta_deg, self.radius_m)

    @property
    def scan_key(self) -> tuple[int, str]:
        """(index, polarization): what the journal, resume and completeness count."""
        return (self.index, self.polarization)

    def to_dict(self) -> dict[str, Any]:
        """Plain JSON-ready dict in field order (tuples become lists; :data:`OPTIONAL_FIELDS`
        at their default left out)."""
        out: dict[str, Any] = {}
        for f in dataclasses.fields(self):
            value = getattr(self, f.name)
            if f.name in OPTIONAL_FIELDS and value == f.default:
                continue
            out[f.name] = list(value) if isinstance(value, tuple) else value
        return out

    def deterministic_dict(self) -> dict[str, Any]:
        """:meth:`to_dict` without the wall-clock fields (for same-seed comparisons)."""
        out = self.to_dict()
        for name in WALL_CLOCK_FIELDS:
            out.pop(name, None)
        return out

    def _canonical_json(self, extra: Mapping[str, Any] | None = None) -> str:
        out = self.to_dict() if extra is None else self.to_dict() | dict(extra)
        return json.dumps(out, separators=(",", ":"), allow_nan=False, ensure_ascii=False)

    def checksum(self) -> str:
        """First :data:`CHECKSUM_HEX_DIGITS` hex digits of the SHA-256 of the record's canonical
        JSON (:meth:`to_json` without the checksum member), UTF-8 encoded."""
        digest = hashlib.sha256(self._canonical_json().encode("utf-8")).hexdigest()
        return digest[:CHECKSUM_HEX_DIGITS]

    def to_json(self) -> str:
        """One canonical JSON line ending with the :data:`CHECKSUM_FIELD` member (no trailing
        newline; strict JSON, no NaN)."""
        return self._canonical_json({CHECKSUM_FIELD: self.checksum()})

    @classmethod
    def from_dict(cls, data: Mapping[str, Any], source: str = "<record>", *,
                  require_checksum: bool = False) -> PointRecord:
        """Build from a dict; any problem raises ScenarioError(source, field, problem).

        A :data:`CHECKSUM_FIELD` member is verified against the record's content whenever it is
        present (:func:`verify_checksum`); ``require_checksum`` also refuses a dict without one.
        """
        if not isinstance(data, Mapping):
            raise ScenarioError(source, "record", f"expected a JSON object, got {data!r}")
        names = [f.name for f in dataclasses.fields(cls)]
        unknown = sorted(set(data) - set(names) - {CHECKSUM_FIELD})
        if unknown:
            raise ScenarioError(source, unknown[0], "unknown record field; valid fields: "
                                + ", ".join([*names, CHECKSUM_FIELD]))
        for required in ("index", "phi_deg", "theta_deg", "radius_m", "status"):
            if required not in data:
                raise ScenarioError(source, required, "missing required field")
        try:
            record = cls(**{k: v for k, v in data.items() if k != CHECKSUM_FIELD})
        except RecordFieldError as exc:
            raise ScenarioError(source, exc.field, exc.problem) from None
        except TypeError as exc:
            raise ScenarioError(source, "record", str(exc)) from None
        verify_checksum(data, record, source, required=require_checksum)
        return record

    @classmethod
    def from_json(cls, text: str, source: str = "<json>", *,
                  require_checksum: bool = False) -> PointRecord:
        """Parse one journal line; errors raise ScenarioError(source, field, problem)."""
        try:
            data = json.loads(text)
        except json.JSONDecodeError as exc:
            raise ScenarioError(source, "record", f"invalid JSON: {exc.msg} at column "
                                f"{exc.colno}") from None
        return cls.from_dict(data, source, require_checksum=require_checksum)


def verify_checksum(data: Mapping[str, Any], record: PointRecord, source: str = "<record>", *,
                    required: bool = False) -> None:
    """The :data:`CHECKSUM_FIELD` member of ``data`` (the dict ``record`` was built from) is the
    record's :meth:`~PointRecord.checksum`; a missing one is refused only when ``required``."""
    if CHECKSUM_FIELD not in data:
        if required:
            raise ScenarioError(source, CHECKSUM_FIELD, "missing: every record of this journal "
                                "layout carries the checksum of its content")
        return
    stated = data[CHECKSUM_FIELD]
    if not (isinstance(stated, str) and len(stated) == CHECKSUM_HEX_DIGITS
            and set(stated) <= _HEX_DIGITS):
        raise ScenarioError(source, CHECKSUM_FIELD, f"expected {CHECKSUM_HEX_DIGITS} lowercase "
                            f"hex digits, got {stated!r}")
    if stated != record.checksum():
        raise ScenarioError(source, CHECKSUM_FIELD, f"{stated} does not match the record's "
                            f"content ({record.checksum()}): the line was changed after it was "
                            "written")


def point_label(key: tuple[int, str]) -> int | str:
    """How completeness names a measurement: the bare index for the co-polar one (what every
    single-polarization run has always shown), ``"<index>/<polarization>"`` otherwise."""
    index, polarization = key
    return index if polarization == CO_POLARIZATION else f"{index}/{polarization}"


def latest_by_key(records: Iterable[PointRecord]) -> dict[tuple[int, str], PointRecord]:
    """Effective record per (index, polarization): the last one in journal order wins."""
    out: dict[tuple[int, str], PointRecord] = {}
    for record in records:
        out[record.scan_key] = record
    return out


def latest_by_index(records: Iterable[PointRecord],
                    polarization: str = CO_POLARIZATION) -> dict[int, PointRecord]:
    """Effective record per index among the records of one polarization (by default the
    co-polar one, which every per-point analysis reads; see module doc)."""
    out: dict[int, PointRecord] = {}
    for record in records:
        if record.polarization == polarization:
            out[record.index] = record
    return out


def done_keys(records: Iterable[PointRecord]) -> frozenset[tuple[int, str]]:
    """(index, polarization) keys whose latest record is terminal; skipped on resume."""
    return frozenset(k for k, r in latest_by_key(records).items()
                     if r.status in TERMINAL_STATUSES)


def done_indices(records: Iterable[PointRecord],
                 polarization: str = CO_POLARIZATION) -> frozenset[int]:
    """Indices whose latest record of ``polarization`` is terminal."""
    return frozenset(i for i, p in done_keys(records) if p == polarization)


@dataclass(frozen=True)
class Completeness:
    """Journal check at the end of a run.

    Entries name measurements by :func:`point_label` (the index; ``"<index>/phi"`` for the
    e_phi reading of a dual-polarization scan).
    ``missing``: expected indices with no terminal record (never reached, or last attempt was a
    fault). ``duplicated``: indices with more than one terminal record. ``invalid`` /
    ``unreachable``: indices whose effective record has that status. ``unexpected``: indices
    not in the expected set. ``complete``: every expected point has exactly one valid
    measurement and nothing else is wrong. ``accounted``: weaker — every expected point has
    exactly one terminal record (the journal itself is whole, some points may be bad).
    """

    expected: int
    missing: tuple[int | str, ...]
    duplicated: tuple[int | str, ...]
    invalid: tuple[int | str, ...]
    unreachable: tuple[int | str, ...] = ()
    unexpected: tuple[int | str, ...] = ()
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


def check_completeness(records: Iterable[PointRecord], expected_indices: Iterable[int],
                       polarizations: Iterable[str] = (CO_POLARIZATION,)) -> Completeness:
    """Compare a journal against the expected point indices, each measured in every one of
    ``polarizations`` (see :class:`Completeness`; entries are :func:`point_label` s)."""
    records = list(records)
    expected = frozenset((int(i), p) for i in expected_indices for p in polarizations)
    terminal_counts: dict[tuple[int, str], int] = {}
    for r in records:
        if r.status in TERMINAL_STATUSES:
            terminal_counts[r.scan_key] = terminal_counts.get(r.scan_key, 0) + 1
        elif r.scan_key in terminal_counts:  # a re-queue: the measurement is taken again
            terminal_counts[r.scan_key] = 0
    latest = latest_by_key(records)
    settled = {k for k, r in latest.items() if r.status in TERMINAL_STATUSES}

    def labels(keys: Iterable[tuple[int, str]]) -> tuple[int | str, ...]:
        order = {p: n for n, p in enumerate(POLARIZATIONS)}
        return tuple(point_label(k) for k in sorted(keys, key=lambda k: (k[0], order[k[1]])))

    return Completeness(
        expected=len(expected),
        missing=labels(expected - settled),
        duplicated=labels(k for k, n in terminal_counts.items() if n > 1),
        invalid=labels(k for k, r in latest.items() if r.status == "invalid" and k in expected),
        unreachable=labels(k for k, r in latest.items()
                           if r.status == "unreachable" and k in expected),
        unexpected=labels(set(latest) - expected),
    )


#: The ``kind`` member that marks a journal line as a :class:`TieRecord` (a point record's line
#: has no ``kind``: journals written before tie records existed read as before).
TIE_KIND = "tie"
#: Most measurements one tie re-queues (a tie every N points re-queues at most N of them).
MAX_REQUEUED = 100_000


@dataclass(frozen=True)
class TieRecord:
    """One reading of the tie point: a reference direction the scan re-measures every N points
    and at its end, so a DUT whose output drifts or drops out is seen in the journal.

    ``number`` counts the run's ties from 0. ``power_dbm`` is the reading (None when it failed:
    see ``reason``); ``drift_db`` its difference from the reference tie (the run's first good
    tie; None for that one). ``good``: the reading is valid and within ``[health]
    tie_drift_db_max`` of the reference. A bad tie re-queues the measurements settled since the
    last good tie: ``requeued`` holds their (index, polarization) keys, and a reader turns each
    into a ``"fault"`` record at this line, so they are measured again, on resume as well.
    ``records_before`` is the number of point records (those made from re-queues included)
    before this line: where the tie sits in the scan.
    """

    number: int
    phi_deg: float
    theta_deg: float
    radius_m: float
    power_dbm: float | None
    drift_db: float | None
    good: bool
    lab_time_s: float
    records_before: int
    wall_time_utc: str = ""
    reason: str | None = None
    requeued: tuple[tuple[int, str], ...] = ()

    def __post_init__(self) -> None:
        set_ = object.__setattr__
        for name in ("number", "records_before"):
            value = _native(getattr(self, name))
            if isinstance(value, bool) or not isinstance(value, int) or value < 0:
                raise RecordFieldError(name, f"expected an integer >= 0, got {value!r}")
            set_(self, name, int(value))
        for name in ("phi_deg", "theta_deg", "radius_m", "lab_time_s"):
            set_(self, name, _as_float(name, getattr(self, name)))
        for name in ("power_dbm", "drift_db"):
            set_(self, name, _as_float(name, getattr(self, name), allow_none=True))
        set_(self, "good", _as_bool("good", self.good))
        if not 0.0 <= self.theta_deg <= 180.0 or self.radius_m <= 0.0:
            raise RecordFieldError("theta_deg", "a tie point needs theta in [0, 180] and a "
                                   f"radius > 0, got {self.theta_deg}, {self.radius_m}")
        if self.good and self.power_dbm is None:
            raise RecordFieldError("power_dbm", "required for a good tie")
        if not self.good and not self.reason:
            raise RecordFieldError("reason", "required for a bad tie")
        set_(self, "requeued", _as_keys(self.requeued))
        if self.good and self.requeued:
            raise RecordFieldError("requeued", "a good tie re-queues nothing")
        for name in ("reason", "wall_time_utc"):
            value = getattr(self, name)
            if value is not None and not isinstance(value, str):
                raise RecordFieldError(name, f"expected a string, got {value!r}")

    def to_dict(self) -> dict[str, Any]:
        out: dict[str, Any] = {"kind": TIE_KIND}
        for f in dataclasses.fields(self):
            value = getattr(self, f.name)
            out[f.name] = [list(k) for k in value] if f.name == "requeued" else value
        return out

    def checksum(self) -> str:
        text = json.dumps(self.to_dict(), separators=(",", ":"), allow_nan=False,
                          ensure_ascii=False)
        return hashlib.sha256(text.encode("utf-8")).hexdigest()[:CHECKSUM_HEX_DIGITS]

    def to_json(self) -> str:
        out = self.to_dict() | {CHECKSUM_FIELD: self.checksum()}
        return json.dumps(out, separators=(",", ":"), allow_nan=False, ensure_ascii=False)

    @classmethod
    def from_dict(cls, data: Mapping[str, Any], source: str = "<record>") -> TieRecord:
        """Build from a journal line's dict (its ``kind`` is :data:`TIE_KIND`); any problem
        raises ScenarioError(source, field, problem). The checksum is always required: tie
        records exist only in journals that carry one."""
        names = [f.name for f in dataclasses.fields(cls)]
        unknown = sorted(set(data) - set(names) - {CHECKSUM_FIELD, "kind"})
        if unknown:
            raise ScenarioError(source, unknown[0], "unknown tie record field; valid fields: "
                                + ", ".join(["kind", *names, CHECKSUM_FIELD]))
        missing = [n for n in names[:9] if n not in data]
        if missing:
            raise ScenarioError(source, missing[0], "missing required field")
        try:
            record = cls(**{k: v for k, v in data.items() if k not in (CHECKSUM_FIELD, "kind")})
        except RecordFieldError as exc:
            raise ScenarioError(source, exc.field, exc.problem) from None
        except TypeError as exc:
            raise ScenarioError(source, "record", str(exc)) from None
        stated = data.get(CHECKSUM_FIELD)
        if stated != record.checksum():
            raise ScenarioError(source, CHECKSUM_FIELD, f"{stated!r} does not match the tie "
                                f"record's content ({record.checksum()}): the line was changed "
                                "after it was written")
        return record


def _as_keys(value: Any) -> tuple[tuple[int, str], ...]:
    if isinstance(value, (str, bytes, Mapping)):
        raise RecordFieldError("requeued", f"expected a list of [index, polarization], got {value!r}")
    try:
        items = list(value)
    except TypeError:
        raise RecordFieldError("requeued", f"expected a list of [index, polarization], got "
                               f"{value!r}") from None
    if len(items) > MAX_REQUEUED:
        raise RecordFieldError("requeued", f"at most {MAX_REQUEUED} keys, got {len(items)}")
    keys = []
    for n, item in enumerate(items):
        ok = (isinstance(item, (list, tuple)) and len(item) == 2 and isinstance(item[0], int)
              and not isinstance(item[0], bool) and item[0] >= 0 and item[1] in POLARIZATIONS)
        if not ok:
            raise RecordFieldError(f"requeued[{n}]", f"expected [index >= 0, one of "
                                   f"{', '.join(POLARIZATIONS)}], got {item!r}")
        keys.append((int(item[0]), str(item[1])))
    if len(set(keys)) != len(keys):
        raise RecordFieldError("requeued", "lists a measurement twice")
    return tuple(keys)


def requeued_fault(superseded: PointRecord, tie: TieRecord) -> PointRecord:
    """The ``"fault"`` record a bad tie stands for at its line, for one measurement it
    re-queues: the superseded measurement's coordinates, the tie's time and reason."""
    return PointRecord(index=superseded.index, phi_deg=superseded.phi_deg,
                       theta_deg=superseded.theta_deg, radius_m=superseded.radius_m,
                       polarization=superseded.polarization, status="fault",
                       reason=f"re-queued by tie {tie.number}: {tie.reason}",
                       lab_time_s=tie.lab_time_s, wall_time_utc=tie.wall_time_utc)
