"""The files ``report --reference`` takes, told apart and read: power CSVs, far-field exports of
full-wave solvers (CST, HFSS) and other runs' datasets.

A power reference (the power CSV of :mod:`raptar_twin.analysis.reference_csv`, another run's
``run.nc``) already holds received powers keyed by point coordinates. A far-field pattern (CST
ASCII, HFSS report CSV or ``.ffd``, the project's pattern CSV) holds the DUT's gain; the run
turns it into expected received power at each of its poses through the twin's free-space link
(``campaign.rundir.reference_powers``). The type is detected from the file's name and first
bytes; an explicit type overrides the detection.
"""

from __future__ import annotations

import os
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from raptar_twin.analysis.reference_csv import PLAUSIBLE_POWER_DBM, load_reference_csv
from raptar_twin.errors import ScenarioError, unknown_choice
from raptar_twin.input_files import check_input_file, read_input_bytes
from raptar_twin.records import point_key
from raptar_twin.rf.pattern_io import detect_pattern_format, load_pattern
from raptar_twin.rf.patterns import TablePattern

#: Reference types and what the report calls them.
REFERENCE_TYPES: dict[str, str] = {
    "power-csv": "power CSV (phi_deg,theta_deg,radius_m,power_dbm)",
    "run-nc": "another run's dataset (run.nc)",
    "cst": "CST far-field ASCII export",
    "hfss-csv": "HFSS far-field report CSV",
    "hfss-ffd": "HFSS far-field data (.ffd)",
    "pattern-csv": "pattern CSV (theta_deg,phi_deg,gain_dbi)",
}
#: The far-field types and the ``rf.pattern_io`` format that reads each.
FAR_FIELD_TYPES: dict[str, str] = {"cst": "cst", "hfss-csv": "hfss", "hfss-ffd": "ffd",
                                   "pattern-csv": "csv"}
#: What the twin's own reference is called where a file's type would be.
TWIN_REFERENCE = {"file": "reference.csv", "type": "twin",
                  "description": "the twin's free-space reference (nominal poses)"}
_NETCDF_MAGIC = (b"\x89HDF\r\n\x1a\n", b"CDF\x01", b"CDF\x02", b"CDF\x05")
_POWER_COLUMNS = ("phi_deg", "theta_deg", "radius_m", "power_dbm")


@dataclass(frozen=True, eq=False)
class ReferenceFile:
    """A reference file read: received powers keyed by ``point_key`` (power CSV, run.nc) or
    the DUT's far-field ``pattern`` (the other types)."""

    path: str
    kind: str
    powers_dbm: Mapping[tuple[float, float, float], float] | None = None
    pattern: TablePattern | None = None

    @property
    def description(self) -> str:
        return REFERENCE_TYPES[self.kind]

    def to_json_dict(self) -> dict[str, Any]:
        return {"file": self.path, "type": self.kind, "description": self.description}


def detect_reference_type(path: str | os.PathLike[str]) -> str:
    """The reference type of a file, from its name and first bytes (ScenarioError if none)."""
    path = Path(path)
    _check_file(path)
    head = read_input_bytes(path, 4096, field="-", what="reference file", head=True)
    if path.suffix.lower() == ".nc" or head.startswith(_NETCDF_MAGIC):
        return "run-nc"
    first = head.decode("utf-8-sig", errors="replace").splitlines()[:1]
    columns = {c.strip().strip('"').lower() for c in first[0].split(",")} if first else set()
    if "gain_dbi" in columns:
        return "pattern-csv"
    # Any power-CSV column names the power CSV, so a missing one is reported as missing.
    if columns & set(_POWER_COLUMNS):
        return "power-csv"
    try:
        fmt = detect_pattern_format(path)
    except ScenarioError:
        raise ScenarioError(str(path), "-", "not a reference file this report reads; types: "
                            + "; ".join(f"{k}: {v}" for k, v in REFERENCE_TYPES.items())) from None
    return {"cst": "cst", "hfss": "hfss-csv", "ffd": "hfss-ffd", "csv": "pattern-csv"}[fmt]


def load_reference_file(path: str | os.PathLike[str], kind: str = "auto",
                        freq_hz: float | None = None) -> ReferenceFile:
    """Read a reference file of type ``kind`` (see :data:`REFERENCE_TYPES`; ``"auto"``:
    detected). ``freq_hz`` picks the frequency of a far-field export that holds several.
    Bad content (missing columns, non-finite numbers, a direction or point given twice) raises
    a one-line ScenarioError naming the file."""
    path = Path(path)
    if kind != "auto" and kind not in REFERENCE_TYPES:
        raise ScenarioError(str(path), "reference_type",
                            unknown_choice("reference type", kind, ("auto", *REFERENCE_TYPES)))
    _check_file(path)
    if kind == "auto":
        kind = detect_reference_type(path)
    if kind == "power-csv":
        return ReferenceFile(str(path), kind, powers_dbm=load_reference_csv(path))
    if kind == "run-nc":
        return ReferenceFile(str(path), kind, powers_dbm=_run_dataset_powers(path))
    try:
        pattern = load_pattern(path, FAR_FIELD_TYPES[kind], freq_hz=freq_hz)
    except UnicodeDecodeError as exc:
        raise ScenarioError(str(path), "-", f"not UTF-8 text: {exc.reason}") from None
    return ReferenceFile(str(path), kind, pattern=pattern)


def _check_file(path: Path) -> None:
    """A regular file (a directory, a FIFO or a device is refused before it is opened)."""
    check_input_file(path, field="-", what="reference file")


def _run_dataset_powers(path: Path) -> dict[tuple[float, float, float], float]:
    """Valid measured powers of a run's dataset (probe along e_theta), keyed by point_key;
    cells the run did not measure are not part of the reference."""
    from raptar_twin.analysis.dataset import open_dataset

    try:
        dataset = open_dataset(path)
    except (OSError, ValueError) as exc:
        raise ScenarioError(str(path), "-", f"not a readable NetCDF run dataset: "
                            f"{str(exc).splitlines()[0] if str(exc) else type(exc).__name__}"
                            ) from None
    if "power_dbm" not in dataset.data_vars:
        raise ScenarioError(str(path), "power_dbm", "missing: not a raptar_twin run dataset")
    power = dataset["power_dbm"]
    if "polarization" in power.dims:
        polarizations = [str(p) for p in dataset["polarization"].values]
        if "theta" not in polarizations:
            raise ScenarioError(str(path), "polarization", "no 'theta' polarization; has "
                                + ", ".join(polarizations))
        power = power.sel(polarization="theta")
    dims = ("radius_m", "theta_deg", "phi_deg")
    if set(power.dims) != set(dims):
        raise ScenarioError(str(path), "power_dbm", f"dimensions {tuple(power.dims)}, expected "
                            f"{dims} (and polarization)")
    values = power.transpose(*dims).values
    radii, thetas, phis = (dataset[d].values for d in dims)
    low, high = PLAUSIBLE_POWER_DBM
    out: dict[tuple[float, float, float], float] = {}
    for i, j, k in zip(*np.nonzero(np.isfinite(values))):
        value = float(values[i, j, k])
        if not low <= value <= high:
            raise ScenarioError(str(path), "power_dbm", f"{value:g} dBm is no received power; "
                                f"must be in [{low:g}, {high:g}] dBm")
        key = point_key(float(phis[k]), float(thetas[j]), float(radii[i]))
        if key in out:  # coordinates that round to one point key
            raise ScenarioError(str(path), "phi_deg", f"two cells at point phi={key[0]} "
                                f"theta={key[1]} r={key[2]}")
        out[key] = value
    if not out:
        raise ScenarioError(str(path), "power_dbm", "no valid measurement in the dataset")
    return out
