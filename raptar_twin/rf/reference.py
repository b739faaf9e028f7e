"""The idealized free-space reference: direct path only, no multipath, no noise, nominal poses.

It stands in for the paper's full-wave reference; scans are compared against it in the power
domain. CSV columns: ``phi_deg,theta_deg,radius_m,power_dbm`` (one row per grid point, in order).
"""

from __future__ import annotations

import csv
import io
import math
import os
import tempfile
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from raptar_twin.errors import ScenarioError
from raptar_twin.rf.link_budget import RfModel

REFERENCE_COLUMNS = ("phi_deg", "theta_deg", "radius_m", "power_dbm")


@dataclass(frozen=True)
class ReferenceRow:
    phi_deg: float
    theta_deg: float
    radius_m: float
    power_dbm: float


def _coords(point) -> tuple[float, float, float]:
    """(phi_deg, theta_deg, radius_m) of a grid point object (e.g. grid.ScanPoint) or a 3-tuple."""
    if hasattr(point, "phi_deg"):
        return float(point.phi_deg), float(point.theta_deg), float(point.radius_m)
    phi, theta, radius = point
    return float(phi), float(theta), float(radius)


def free_space_reference(model: RfModel, points: Sequence, T_world_dut: np.ndarray,
                         probe_poses: Sequence[np.ndarray]) -> np.ndarray:
    """Reference power (dBm) at each grid point; ``probe_poses[i]`` is point i's nominal pose."""
    if len(points) != len(probe_poses):
        raise ValueError(f"{len(points)} points but {len(probe_poses)} probe poses")
    return np.array([model.free_space_power_dbm(T, T_world_dut) for T in probe_poses], dtype=float)


def reference_rows(points: Sequence, power_dbm: Sequence[float]) -> tuple[ReferenceRow, ...]:
    if len(points) != len(power_dbm):
        raise ValueError(f"{len(points)} points but {len(power_dbm)} powers")
    return tuple(ReferenceRow(*_coords(p), float(v)) for p, v in zip(points, power_dbm))


def write_reference_csv(path: str | Path, points: Sequence, power_dbm: Sequence[float]) -> None:
    """Write atomically (temp file + os.replace), so a reader never sees a partial file."""
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(REFERENCE_COLUMNS)
    for row in reference_rows(points, power_dbm):
        w.writerow([f"{row.phi_deg:.9g}", f"{row.theta_deg:.9g}", f"{row.radius_m:.9g}", f"{row.power_dbm:.6f}"])
    path = Path(path)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "w", encoding="utf-8", newline="") as fh:
            fh.write(buf.getvalue())
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise


def read_reference_csv(path: str | Path) -> tuple[ReferenceRow, ...]:
    with open(path, encoding="utf-8", newline="") as fh:
        reader = csv.reader(fh)
        header = next(reader, None)
        if header is None or tuple(h.strip() for h in header) != REFERENCE_COLUMNS:
            raise ScenarioError(str(path), "line 1", f"header must be {','.join(REFERENCE_COLUMNS)}, got {header!r}")
        rows = []
        for line_no, row in enumerate(reader, start=2):
            if not row:
                continue
            if len(row) != len(REFERENCE_COLUMNS):
                raise ScenarioError(str(path), f"line {line_no}", f"expected 4 columns, got {len(row)}")
            try:
                vals = [float(v) for v in row]
            except ValueError:
                raise ScenarioError(str(path), f"line {line_no}", f"not a number in {row!r}") from None
            if not all(math.isfinite(v) for v in vals):
                raise ScenarioError(str(path), f"line {line_no}", f"non-finite value in {row!r}")
            rows.append(ReferenceRow(*vals))
    return tuple(rows)
