"""scan.csv: the effective record per measurement as one flat table, for spreadsheets and as
another run's reference (its first columns are the reference CSV's)."""

from __future__ import annotations

import csv
import io
import os
from collections.abc import Iterable
from pathlib import Path
from typing import Any

from raptar_twin.files import write_text_atomic
from raptar_twin.records import CO_POLARIZATION, POLARIZATIONS, POS_LEN, Q_LEN, PointRecord, latest_by_key

#: scan.csv columns. The first four after ``index`` match the reference CSV format so a scan
#: can serve as another run's reference (rows without power are then rejected by the loader).
SCAN_CSV_COLUMNS: tuple[str, ...] = (
    "index", "phi_deg", "theta_deg", "radius_m", "power_dbm", "status", "valid", "reason",
    "lab_time_s", "wall_time_utc", "motion_s", "settle_s", "dwell_s", "acquire_s",
    "planning_ms", "planner", "path_length_rad", "home_fallback", "noise_floor_dbm",
    "probe_x_m", "probe_y_m", "probe_z_m",
    *(f"q{i}_rad" for i in range(1, Q_LEN + 1)),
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
    """Write the effective record per measurement (sorted by index, co-polar first) as
    scan.csv, atomically; a run that measured another polarization gets a last
    ``polarization`` column."""
    latest = latest_by_key(records)
    dual = any(p != CO_POLARIZATION for _, p in latest)
    buf = io.StringIO()
    writer = csv.writer(buf, lineterminator="\n")
    writer.writerow(SCAN_CSV_COLUMNS + (("polarization",) if dual else ()))
    for (_, pol), r in sorted(latest.items(), key=lambda kv: (kv[0][0],
                                                              POLARIZATIONS.index(kv[0][1]))):
        probe = r.probe_position_true_m or (None,) * POS_LEN
        q = r.q_rad or (None,) * Q_LEN
        row = [r.index, r.phi_deg, r.theta_deg, r.radius_m, r.power_dbm, r.status, r.valid,
               r.reason, r.lab_time_s, r.wall_time_utc, r.motion_s, r.settle_s, r.dwell_s,
               r.acquire_s, r.planning_ms, r.planner, r.path_length_rad, r.home_fallback,
               r.noise_floor_dbm, *probe, *q, *((pol,) if dual else ())]
        writer.writerow([_csv_cell(v) for v in row])
    return write_text_atomic(path, buf.getvalue())
