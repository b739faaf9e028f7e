"""A run as a labelled array: an xarray Dataset over (radius, theta, phi, polarization).

The journal is the record of what happened; the dataset is how an antenna engineer reads it:
``xarray.open_dataset("run.nc")`` (NetCDF4 through h5netcdf) with no raptar_twin installed.
Each grid point's *effective* record (the last one for its index and polarization) fills one
cell; cells the grid does not sample (shells with other steps) stay NaN, and ``status`` says
what happened where a point was sampled. The ``polarization`` axis holds the run's probe
polarizations: "theta" (co-polar), and "phi" (cross-polar, the probe rolled 90 deg) for a
dual-polarization run, which also gets ``total_power_dbm`` (both readings summed in mW) and
``cross_polar_ratio_db`` (phi minus theta) over (radius, theta, phi). Units are in each
variable's ``units`` attribute (CF Conventions, :data:`CF_CONVENTIONS`); the run's scenario,
seed, backends, versions and the analyzer's settings are dataset attributes (nested values as
JSON text, since NetCDF attributes are flat).
"""

from __future__ import annotations

import io
import itertools
import json
import threading
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import xarray as xr
from xarray.backends import H5NetCDFStore

from raptar_twin.files import write_bytes_atomic
from raptar_twin.records import (
    CO_POLARIZATION,
    POS_LEN,
    Q_LEN,
    STATUSES,
    PointRecord,
    latest_by_key,
)

DATASET_NAME = "run.nc"
#: The CF Conventions the file follows: units and long_name on every variable, flag_values and
#: flag_meanings on the status codes. The CF standard-name table (earth science) has no name
#: for a received power, a probe angle or a joint, so none is given rather than a wrong one.
CF_CONVENTIONS = "CF-1.10"
NETCDF_ENGINE = "h5netcdf"
#: ``status`` codes, with their names in the variable's ``flag_meanings`` (CF convention);
#: -1: the grid has no point there.
NOT_SAMPLED = -1
DIMS = ("radius_m", "theta_deg", "phi_deg", "polarization")


def _axis(values: Iterable[float]) -> np.ndarray:
    return np.array(sorted(set(values)), dtype=float)


def _lookup(mapping: Mapping, index: int, polarization: str) -> Any:
    """A value keyed by (index, polarization), or by the bare index for the co-polar one."""
    if (index, polarization) in mapping:
        return mapping[(index, polarization)]
    return mapping.get(index) if polarization == CO_POLARIZATION else None


def build_dataset(records: Iterable[PointRecord], planned_probe_m: Mapping[Any, Sequence[float]],
                  reference_dbm: Mapping[Any, float] | None, attrs: Mapping[str, Any],
                  expected: Sequence[tuple[int, float, float, float]],
                  polarizations: Sequence[str] = (CO_POLARIZATION,)) -> xr.Dataset:
    """The run's dataset.

    ``expected``: (index, phi_deg, theta_deg, radius_m) of every grid point, each measured in
    every one of ``polarizations``; ``planned_probe_m`` the nominal probe aperture position and
    ``reference_dbm`` the reference power (None: no reference), keyed by (index, polarization)
    or, for the co-polar reading, by the index; ``attrs`` run metadata (nested values become
    JSON).
    """
    axes = _Axes(radii=_axis(p[3] for p in expected), thetas=_axis(p[2] for p in expected),
                 phis=_axis(p[1] % 360.0 for p in expected), polarizations=tuple(polarizations))
    cells = _fill_cells(axes, latest_by_key(records), planned_probe_m, reference_dbm, expected)
    data_vars = _data_vars(cells)
    if len(axes.polarizations) > 1:
        data_vars.update(_polarization_sums(data_vars["power_dbm"][1], axes.polarizations))
    return xr.Dataset(data_vars, _coords(axes),
                      attrs=_flat_attrs({"Conventions": CF_CONVENTIONS, **attrs}))


@dataclass(frozen=True)
class _Axes:
    """The dataset's sorted coordinate values (phi wrapped into [0, 360))."""

    radii: np.ndarray
    thetas: np.ndarray
    phis: np.ndarray
    polarizations: tuple[str, ...]

    @property
    def shape(self) -> tuple[int, int, int, int]:
        return (len(self.radii), len(self.thetas), len(self.phis), len(self.polarizations))

    def cell(self, phi_deg: float, theta_deg: float, radius_m: float,
             polarization_index: int) -> tuple[int, int, int, int]:
        return (int(np.searchsorted(self.radii, radius_m)),
                int(np.searchsorted(self.thetas, theta_deg)),
                int(np.searchsorted(self.phis, phi_deg % 360.0)), polarization_index)


@dataclass(frozen=True)
class _Cells:
    """Every per-cell array of the dataset, NaN (or the not-sampled code) where nothing is."""

    power: np.ndarray
    ref: np.ndarray
    floor: np.ndarray
    lab_t: np.ndarray
    status: np.ndarray
    index: np.ndarray
    q: np.ndarray
    probe_true: np.ndarray
    probe_planned: np.ndarray


def _fill_cells(axes: _Axes, latest: Mapping[tuple[int, str], PointRecord],
                planned_probe_m: Mapping[Any, Sequence[float]],
                reference_dbm: Mapping[Any, float] | None,
                expected: Sequence[tuple[int, float, float, float]]) -> _Cells:
    shape = axes.shape

    def full(extra: tuple[int, ...] = ()) -> np.ndarray:
        return np.full(shape + extra, np.nan)

    c = _Cells(power=full(), ref=full(), floor=full(), lab_t=full(),
               status=np.full(shape, NOT_SAMPLED, dtype=np.int8),
               index=np.full(shape, -1, dtype=np.int32), q=full((Q_LEN,)),
               probe_true=full((POS_LEN,)), probe_planned=full((POS_LEN,)))
    for (i, phi, theta, radius), (k, pol) in itertools.product(expected,
                                                                enumerate(axes.polarizations)):
        cell = axes.cell(phi, theta, radius, k)
        c.index[cell] = i
        planned = _lookup(planned_probe_m, i, pol)
        if planned is not None:
            c.probe_planned[cell] = planned
        value = None if reference_dbm is None else _lookup(reference_dbm, i, pol)
        if value is not None:
            c.ref[cell] = value
        r = latest.get((i, pol))
        if r is not None:
            _fill_record(c, cell, r)
    return c


def _fill_record(c: _Cells, cell: tuple[int, int, int, int], r: PointRecord) -> None:
    c.status[cell] = STATUSES.index(r.status)
    c.lab_t[cell] = r.lab_time_s
    for target, value in ((c.power, r.power_dbm), (c.floor, r.noise_floor_dbm), (c.q, r.q_rad),
                          (c.probe_true, r.probe_position_true_m)):
        if value is not None:
            target[cell] = value


def _data_vars(c: _Cells) -> dict[str, tuple]:
    valid = c.status == STATUSES.index("measured")
    error = np.where(valid, c.power - c.ref, np.nan)
    dims, joint, xyz = DIMS, (*DIMS, "joint"), (*DIMS, "xyz")
    return {
        "power_dbm": (dims, np.where(valid, c.power, np.nan),
                      _units("dBm", "received power (MAX HOLD peak), valid points only")),
        "power_raw_dbm": (dims, c.power, _units("dBm", "acquired power, also where invalid")),
        "reference_dbm": (dims, c.ref, _units("dBm", "reference received power")),
        "error_db": (dims, error, _units("dB", "power_dbm - reference_dbm")),
        "status": (dims, c.status, {
            "long_name": "what happened at the point (its last journal record)",
            "flag_values": np.array([NOT_SAMPLED, *range(len(STATUSES))], dtype=np.int8),
            "flag_meanings": " ".join(("not_sampled", *STATUSES))}),
        "valid": (dims, valid.astype(np.int8), {
            "long_name": "1 where status is measured",
            "flag_values": np.array([0, 1], dtype=np.int8), "flag_meanings": "not_valid valid"}),
        "scan_index": (dims, c.index, {"long_name": "journal index (scan order); -1 not sampled"}),
        "noise_floor_dbm": (dims, c.floor, _units("dBm", "analyzer noise-floor estimate")),
        "lab_time_s": (dims, c.lab_t, _units("s", "lab timeline at acquisition")),
        "q_rad": (joint, c.q, _units("rad", "executed joint configuration")),
        "probe_position_true_m": (xyz, c.probe_true,
                                  _units("m", "true probe aperture position (base frame)")),
        "probe_position_planned_m": (xyz, c.probe_planned,
                                     _units("m", "nominal probe aperture target (base frame)")),
    }


def _coords(axes: _Axes) -> dict[str, tuple]:
    return {"radius_m": ("radius_m", axes.radii, _units("m", "sampling-sphere radius")),
            "theta_deg": ("theta_deg", axes.thetas, _units("deg", "polar angle from boresight")),
            "phi_deg": ("phi_deg", axes.phis, _units("deg", "azimuth")),
            "polarization": ("polarization", np.array(axes.polarizations),
                             {"long_name": "probe E-field along e_theta (co-polar) or e_phi "
                              "(cross-polar: the probe rolled 90 deg about boresight)"}),
            "joint": ("joint", np.arange(1, Q_LEN + 1)),
            "xyz": ("xyz", np.array(["x", "y", "z"]))}


def _polarization_sums(power_dbm: np.ndarray, polarizations: Sequence[str]) -> dict[str, tuple]:
    """Total (co- plus cross-polar, summed in mW) power and the cross-polar ratio."""
    co = power_dbm[..., 0]
    cross = power_dbm[..., list(polarizations).index("phi")]
    plane = DIMS[:3]
    return {
        "total_power_dbm": (plane, 10.0 * np.log10(10.0 ** (co / 10.0) + 10.0 ** (cross / 10.0)),
                            _units("dBm", "co- plus cross-polar power (summed in mW), where "
                                   "both are valid")),
        "cross_polar_ratio_db": (plane, cross - co,
                                 _units("dB", "cross-polar (phi) minus co-polar (theta) power")),
    }


def _units(units: str, long_name: str) -> dict[str, str]:
    return {"units": units, "long_name": long_name}


def _flat_attrs(attrs: Mapping[str, Any]) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for key, value in attrs.items():
        if isinstance(value, bool):
            out[key] = int(value)
        elif isinstance(value, (str, int, float)):
            out[key] = value
        elif value is not None:
            out[key] = json.dumps(value, sort_keys=True)
    return out


def netcdf_bytes(dataset: xr.Dataset) -> bytes:
    """``dataset`` as NetCDF4 file bytes (h5netcdf).

    The store gets its own lock: left to choose, xarray asks the active Dask scheduler for one,
    and inside a Dask worker (sweep, check, reproduce) a distributed lock named after an
    in-memory buffer does not exist.
    """
    buffer = io.BytesIO()
    store = H5NetCDFStore.open(buffer, mode="w", lock=threading.Lock())
    try:
        dataset.dump_to_store(store)
    finally:
        store.close()
    return buffer.getvalue()


def write_dataset(dataset: xr.Dataset, path: str | Path) -> Path:
    """Write ``dataset`` as NetCDF4 (h5netcdf), atomically: a crash leaves the old file."""
    return write_bytes_atomic(path, netcdf_bytes(dataset))


def open_dataset(path: str | Path) -> xr.Dataset:
    """Read a run's dataset fully into memory (the file is closed again)."""
    with xr.open_dataset(path, engine=NETCDF_ENGINE) as ds:
        return ds.load()


def add_point_variables(path: str | Path,
                        variables: Mapping[str, tuple[Mapping[int, float], str, str]],
                        polarization: str = CO_POLARIZATION) -> Path:
    """Add (or replace) per-point variables in a run's dataset file, atomically.

    ``variables``: name -> (value by scan index, units, long_name); cells are found through the
    dataset's ``scan_index``, points without a value are NaN.
    """
    ds = open_dataset(path)
    index = ds["scan_index"].sel(polarization=polarization).values
    for name, (values, units, long_name) in variables.items():
        grid = np.full(index.shape, np.nan)
        for cell in zip(*np.nonzero(index >= 0)):
            value = values.get(int(index[cell]))
            if value is not None:
                grid[cell] = value
        ds[name] = (DIMS[:3], grid, _units(units, long_name))
    return write_dataset(ds, path)
