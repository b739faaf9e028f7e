"""A run's measured pattern in the formats other tools read: NetCDF, the power CSV, CST ASCII.

Works on the run's dataset (:mod:`raptar_twin.analysis.dataset`). The power CSV is the reference
format ``report --reference`` reads (``phi_deg,theta_deg,radius_m,power_dbm``, valid points
only). The CST far-field ASCII holds one radius as a *relative* pattern: received power
normalized to its peak (0 dB at the peak), in an ``Abs(Rel. power)[dB]`` column (relative
power, not a gain: no dBi), on the full theta-phi grid, so :func:`raptar_twin.rf.pattern_io.read_cst_farfield` reads it back.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from raptar_twin.analysis.reference_csv import write_reference_csv
from raptar_twin.errors import ScenarioError
from raptar_twin.files import check_output_path, write_bytes_atomic
from raptar_twin.rf.pattern_io import write_cst_farfield
from raptar_twin.rf.patterns import TablePattern

EXPORT_FORMATS = {"netcdf": ".nc", "csv": ".csv", "cst": ".txt"}


def cst_pattern(dataset: Any, radius_m: float | None, source: str) -> TablePattern:
    """The measured relative pattern (dB re peak) at one radius, theta-polarized probe."""
    radii = [float(r) for r in dataset.radius_m.values]
    if radius_m is None:
        if len(radii) > 1:
            raise ScenarioError(source, "radius_m", "the run has several radii "
                                f"({', '.join(f'{r:g}' for r in radii)} m); choose one")
        radius_m = radii[0]
    matches = [r for r in radii if abs(r - radius_m) < 1e-9]
    if not matches:
        raise ScenarioError(source, "radius_m", f"{radius_m:g} m is not in the run; radii: "
                            + ", ".join(f"{r:g}" for r in radii))
    power = dataset.power_dbm.sel(radius_m=matches[0], polarization="theta").values
    missing = int(np.count_nonzero(~np.isfinite(power)))
    if missing:
        raise ScenarioError(source, "power_dbm", f"{missing} of {power.size} grid cells at "
                            f"{radius_m:g} m have no valid measurement; a CST far field needs "
                            "the full theta-phi grid")
    relative_db = power - np.max(power)
    return TablePattern(dataset.theta_deg.values, dataset.phi_deg.values, relative_db,
                        name=f"{dataset.attrs.get('scenario', 'run')} r={radius_m:g} m")


def export_dataset(dataset: Any, fmt: str, out: str | Path, *, radius_m: float | None = None,
                   source: str = "<export>") -> Path:
    """Write ``dataset`` in ``fmt`` (see :data:`EXPORT_FORMATS`) to ``out``; everything is
    checked before the file is written."""
    if fmt not in EXPORT_FORMATS:
        raise ScenarioError(source, "format", f"unknown format {fmt!r}; valid choices: "
                            + ", ".join(EXPORT_FORMATS))
    out = check_output_path(out)  # an existing directory, device or link is refused first
    if fmt == "netcdf":
        from raptar_twin.analysis.dataset import netcdf_bytes

        data = netcdf_bytes(dataset)
        out.parent.mkdir(parents=True, exist_ok=True)
        return write_bytes_atomic(out, data)
    if fmt == "cst":
        pattern = cst_pattern(dataset, radius_m, source)
        out.parent.mkdir(parents=True, exist_ok=True)
        write_cst_farfield(out, pattern, quantity="Rel. power", unit="dB")
        return out
    rows = dataset[["power_dbm"]].sel(polarization="theta").to_dataframe().dropna()
    coords = [(float(phi), float(theta), float(r)) for r, theta, phi in rows.index]
    if not coords:
        raise ScenarioError(source, "power_dbm", "the run has no valid measurement to export")
    out.parent.mkdir(parents=True, exist_ok=True)
    return write_reference_csv(out, coords, [float(v) for v in rows["power_dbm"]])
