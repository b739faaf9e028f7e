"""Reference-pattern CSV files (``phi_deg,theta_deg,radius_m,power_dbm``): the one reader and the
one writer. A run writes its twin reference as ``reference.csv``; ``report --reference`` reads
an external one (measured, or exported from a full-wave solver) keyed by point coordinates.
"""

from __future__ import annotations

import csv
import io
import math
import os
from collections.abc import Sequence
from pathlib import Path

from raptar_twin.errors import ScenarioError
from raptar_twin.files import write_text_atomic
from raptar_twin.input_files import read_input_bytes
from raptar_twin.records import PLAUSIBLE_POWER_DBM, point_key  # the journal's own bound

REFERENCE_COLUMNS: tuple[str, ...] = ("phi_deg", "theta_deg", "radius_m", "power_dbm")


def load_reference_csv(path: str | os.PathLike[str]) -> dict[tuple[float, float, float], float]:
    """Load a reference pattern CSV -> {point_key(phi, theta, r): power_dbm}.

    The header must contain ``phi_deg, theta_deg, radius_m, power_dbm`` (any order; extra
    columns are ignored). Every row needs finite numbers, theta in [0, 180], radius > 0, and no
    two rows may share a point key. Problems raise one-line
    ScenarioError(path, "row N.column", problem); N counts data rows from 1 (header excluded).
    """
    name = str(path)
    reader = csv.reader(io.StringIO(_read_text(Path(path))))
    header = _checked_header(name, next(reader, None))
    columns = {c: header.index(c) for c in REFERENCE_COLUMNS}
    out: dict[tuple[float, float, float], float] = {}
    row_no = 0
    for row in reader:
        if not row or all(not cell.strip() for cell in row):
            continue  # blank lines (e.g. trailing) carry nothing
        row_no += 1
        if len(row) != len(header):
            raise ScenarioError(name, f"row {row_no}", f"has {len(row)} fields, header has "
                                f"{len(header)} (line {reader.line_num})")
        values = _row_values(name, row_no, reader.line_num, row, columns)
        key = point_key(values["phi_deg"], values["theta_deg"], values["radius_m"])
        if key in out:
            raise ScenarioError(name, f"row {row_no}", f"duplicate point phi={key[0]} "
                                f"theta={key[1]} r={key[2]}")
        out[key] = values["power_dbm"]
    if not out:
        raise ScenarioError(name, "row 1", "no data rows")
    return out


#: The largest power CSV read: 100,000 points of ~60 bytes a row, with room.
MAX_REFERENCE_CSV_BYTES = 64 << 20


def _read_text(path: Path) -> str:
    try:
        return read_input_bytes(path, MAX_REFERENCE_CSV_BYTES, field="-",
                                what="reference CSV file").decode("utf-8-sig")
    except FileNotFoundError:
        raise ScenarioError(str(path), "-", "file not found") from None
    except IsADirectoryError:
        raise ScenarioError(str(path), "-", "is a directory, not a reference CSV file") from None
    except OSError as exc:
        raise ScenarioError(str(path), "-", f"cannot read: {exc.strerror}") from None
    except UnicodeDecodeError as exc:
        raise ScenarioError(str(path), "-", f"not UTF-8 text: {exc.reason}") from None


def _checked_header(name: str, header: list[str] | None) -> list[str]:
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
    return header


def _row_values(name: str, row_no: int, line_no: int, row: list[str],
                columns: dict[str, int]) -> dict[str, float]:
    values: dict[str, float] = {}
    for column in REFERENCE_COLUMNS:
        cell = row[columns[column]].strip()
        try:
            value = float(cell)
        except ValueError:
            raise ScenarioError(name, f"row {row_no}.{column}",
                                f"expected a number, got {cell!r} (line {line_no})") from None
        if not math.isfinite(value):
            raise ScenarioError(name, f"row {row_no}.{column}",
                                f"must be finite, got {cell!r} (line {line_no})")
        values[column] = value
    if not 0.0 <= values["theta_deg"] <= 180.0:
        raise ScenarioError(name, f"row {row_no}.theta_deg",
                            f"must be in [0, 180], got {values['theta_deg']}")
    if values["radius_m"] <= 0.0:
        raise ScenarioError(name, f"row {row_no}.radius_m",
                            f"must be > 0, got {values['radius_m']}")
    low, high = PLAUSIBLE_POWER_DBM
    if not low <= values["power_dbm"] <= high:
        raise ScenarioError(name, f"row {row_no}.power_dbm",
                            f"{values['power_dbm']:g} dBm is no received power; must be in "
                            f"[{low:g}, {high:g}] dBm")
    return values


def write_reference_csv(path: str | os.PathLike[str], coords: Sequence[tuple[float, float, float]],
                        power_dbm: Sequence[float]) -> Path:
    """One row per (phi_deg, theta_deg, radius_m) in ``coords``, atomically."""
    if len(coords) != len(power_dbm):
        raise ValueError(f"{len(coords)} points but {len(power_dbm)} powers")
    buf = io.StringIO()
    writer = csv.writer(buf, lineterminator="\n")
    writer.writerow(REFERENCE_COLUMNS)
    for (phi, theta, radius), power in zip(coords, power_dbm):
        writer.writerow([f"{phi:.9g}", f"{theta:.9g}", f"{radius:.9g}", f"{power:.6f}"])
    return write_text_atomic(path, buf.getvalue())
