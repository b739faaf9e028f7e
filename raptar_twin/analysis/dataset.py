"""A run as a labelled array: an xarray Dataset over (radius, theta, phi, polarization).

The journal is the record of what happened; the dataset is how an antenna engineer reads it:
``xarray.open_dataset("run.nc")`` (NetCDF4 through h5netcdf) with no raptar_twin installed.
Each grid point's *effective* record (the last one for its index and polarization) fills one
cell; cells the grid does not sample (shells with other steps) stay NaN, and ``status`` says
what happened where a point was sampled. The ``polarization`` axis holds the run's probe
polarizations: "theta" (co-polar), and "phi" (cross-polar, the probe rolled 90 deg) for a
dual-polarization run, which also gets ``total_power_dbm`` (both readings summed in mW) and
``cross_polar_ratio_db`` (phi minus theta) over (radius, theta, phi). Units are in each variable's ``units`` attribute; the run's scenario,
seed, backends and versions are dataset attributes (nested values as JSON text, since NetCDF
attributes are flat).
"""

from __future__ import annotations

import io
import itertools
import json
import threading
from collections.abc import Iterable, Mapping, Sequence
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
    latest = latest_by_key(records)
    radii = _axis(p[3] for p in expected)
    thetas = _axis(p[2] for p in expected)
    phis = _axis(p[1] % 360.0 for p in expected)
    pols = tuple(polarizations)
    shape = (len(radii), len(thetas), len(phis), len(pols))

    def full(fill: float = np.nan, extra: tuple[int, ...] = ()) -> np.ndarray:
        return np.full(shape + extra, fill)

    power, ref, floor, lab_t = full(), full(), full(), full()
    status = np.full(shape, NOT_SAMPLED, dtype=np.int8)
    index = np.full(shape, -1, dtype=np.int32)
    q = full(extra=(Q_LEN,))
    probe_true, probe_planned = full(extra=(POS_LEN,)), full(extra=(POS_LEN,))
    for (i, phi, theta, radius), (k, pol) in itertools.product(expected, enumerate(pols)):
        cell = (int(np.searchsorted(radii, radius)), int(np.searchsorted(thetas, theta)),
                int(np.searchsorted(phis, phi % 360.0)), k)
        index[cell] = i
        planned = _lookup(planned_probe_m, i, pol)
        if planned is not None:
            probe_planned[cell] = planned
        value = None if reference_dbm is None else _lookup(reference_dbm, i, pol)
        if value is not None:
            ref[cell] = value
        r = latest.get((i, pol))
        if r is None:
            continue
        status[cell] = STATUSES.index(r.status)
        lab_t[cell] = r.lab_time_s
        if r.power_dbm is not None:
            power[cell] = r.power_dbm
        if r.noise_floor_dbm is not None:
            floor[cell] = r.noise_floor_dbm
        if r.q_rad is not None:
            q[cell] = r.q_rad
        if r.probe_position_true_m is not None:
            probe_true[cell] = r.probe_position_true_m
    valid = status == STATUSES.index("measured")
    error = np.where(valid, power - ref, np.nan)
    dims, joint, xyz = DIMS, (*DIMS, "joint"), (*DIMS, "xyz")
    data_vars = {
        "power_dbm": (dims, np.where(valid, power, np.nan),
                      _units("dBm", "received power (MAX HOLD peak), valid points only")),
        "power_raw_dbm": (dims, power, _units("dBm", "acquired power, also where invalid")),
        "reference_dbm": (dims, ref, _units("dBm", "reference received power")),
        "error_db": (dims, error, _units("dB", "power_dbm - reference_dbm")),
        "status": (dims, status, {
            "long_name": "what happened at the point (its last journal record)",
            "flag_values": np.array([NOT_SAMPLED, *range(len(STATUSES))], dtype=np.int8),
            "flag_meanings": " ".join(("not_sampled", *STATUSES))}),
        "valid": (dims, valid.astype(np.int8), {"long_name": "1 where status is measured"}),
        "scan_index": (dims, index, {"long_name": "journal index (scan order); -1 not sampled"}),
        "noise_floor_dbm": (dims, floor, _units("dBm", "analyzer noise-floor estimate")),
        "lab_time_s": (dims, lab_t, _units("s", "lab timeline at acquisition")),
        "q_rad": (joint, q, _units("rad", "executed joint configuration")),
        "probe_position_true_m": (xyz, probe_true,
                                  _units("m", "true probe aperture position (base frame)")),
        "probe_position_planned_m": (xyz, probe_planned,
                                     _units("m", "nominal probe aperture target (base frame)")),
    }
    coords = {"radius_m": ("radius_m", radii, _units("m", "sampling-sphere radius")),
              "theta_deg": ("theta_deg", thetas, _units("deg", "polar angle from boresight")),
              "phi_deg": ("phi_deg", phis, _units("deg", "azimuth")),
              "polarization": ("polarization", np.array(pols),
                               {"long_name": "probe E-field along e_theta (co-polar) or e_phi "
                                "(cross-polar: the probe rolled 90 deg about boresight)"}),
              "joint": ("joint", np.arange(1, Q_LEN + 1)),
              "xyz": ("xyz", np.array(["x", "y", "z"]))}
    if len(pols) > 1:
        co_mw = 10.0 ** (data_vars["power_dbm"][1][..., 0] / 10.0)
        cross = data_vars["power_dbm"][1][..., pols.index("phi")]
        plane = DIMS[:3]
        data_vars["total_power_dbm"] = (plane, 10.0 * np.log10(co_mw + 10.0 ** (cross / 10.0)),
                                        _units("dBm", "co- plus cross-polar power (summed in "
                                               "mW), where both are valid"))
        data_vars["cross_polar_ratio_db"] = (plane, cross - data_vars["power_dbm"][1][..., 0],
                                             _units("dB", "cross-polar (phi) minus co-polar "
                                                    "(theta) power"))
    return xr.Dataset(data_vars, coords, attrs=_flat_attrs(attrs))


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
