"""A 60.5 GHz microstrip patch in openEMS: its nf2ff far field and its near field on two planes.

The independent solver behind ``tests/unit/test_openems_patch.py``: the FDTD result is written as
a small HDF5 fixture (``tests/fixtures/openems_patch_60g.h5``) so the default tests need no
openEMS. Run it with the system Python that Debian's ``python3-openems`` installs into:

    apt-get install -y openems python3-openems python3-h5py
    /usr/bin/python3 tools/openems_patch.py [--out tests/fixtures/openems_patch_60g.h5]

The model follows openEMS's own ``python/Tutorials/Simple_Patch_Antenna.py`` (a lumped-port-fed
patch on a finite grounded substrate, nf2ff box), scaled to 60.5 GHz: a 1.30 x 1.65 mm patch on
0.127 mm of eps_r 3.38 over a 3 x 3 mm ground. The near field is dumped in the frequency domain
on two 20 x 20 mm planes at z = 10 and 20 mm (2 and 4 wavelengths; the domain that would hold
planes at the scan's 40 and 80 mm is 30 times larger and takes hours here); the far field comes
from openEMS's own nf2ff of the same run over the whole sphere. Both are phasors of the same
frequency-domain dumps, in openEMS's exp(+j omega t) convention (the fixture says so).

Debian 12's module still uses the removed ``numpy.float`` alias, restored before import.
"""

from __future__ import annotations

import argparse
import os
import tempfile
import time

import numpy as np

np.float = float  # Debian 12's openEMS module still uses the alias numpy removed

from CSXCAD import ContinuousStructure  # noqa: E402
from openEMS import openEMS  # noqa: E402
from openEMS.physical_constants import C0, EPS0  # noqa: E402

FREQUENCY_HZ = 60.5e9
PATCH_X_MM, PATCH_Y_MM = 1.30, 1.65  # x is the resonant length (the feed is offset along x)
SUBSTRATE_MM, SUBSTRATE_T_MM, SUBSTRATE_EPS_R, SUBSTRATE_CELLS = 3.0, 0.127, 3.38, 4
FEED_X_MM = -0.30
PLANE_Z_MM = (10.0, 20.0)
PLANE_HALF_MM = 10.0
AIR_CELL_MM = C0 / FREQUENCY_HZ / 1e-3 / 12  # lambda / 12 in air
# The planes stay clear of the 8-cell PML (3.3 mm) on every side, with room to spare.
BOX_MM = np.array([[-16.0, 16.0], [-16.0, 16.0], [-4.0, 28.0]])


def build(sim_path: str):
    fdtd = openEMS(NrTS=40000, EndCriteria=1e-4)
    fdtd.SetGaussExcite(FREQUENCY_HZ, 10e9)
    fdtd.SetBoundaryCond(["PML_8"] * 6)
    csx = ContinuousStructure()
    fdtd.SetCSX(csx)
    mesh = csx.GetGrid()
    mesh.SetDeltaUnit(1e-3)
    for axis, (lo, hi) in zip("xyz", BOX_MM, strict=True):
        mesh.AddLine(axis, [lo, hi])
    patch = csx.AddMetal("patch")
    patch.AddBox(priority=10, start=[-PATCH_X_MM / 2, -PATCH_Y_MM / 2, SUBSTRATE_T_MM],
                 stop=[PATCH_X_MM / 2, PATCH_Y_MM / 2, SUBSTRATE_T_MM])
    fdtd.AddEdges2Grid(dirs="xy", properties=patch, metal_edge_res=AIR_CELL_MM / 8)
    kappa = 1e-3 * 2 * np.pi * FREQUENCY_HZ * EPS0 * SUBSTRATE_EPS_R  # loss tangent 1e-3
    substrate = csx.AddMaterial("substrate", epsilon=SUBSTRATE_EPS_R, kappa=kappa)
    half = SUBSTRATE_MM / 2
    substrate.AddBox(priority=0, start=[-half, -half, 0], stop=[half, half, SUBSTRATE_T_MM])
    mesh.AddLine("z", np.linspace(0, SUBSTRATE_T_MM, SUBSTRATE_CELLS + 1))
    ground = csx.AddMetal("gnd")
    ground.AddBox(priority=10, start=[-half, -half, 0], stop=[half, half, 0])
    fdtd.AddEdges2Grid(dirs="xy", properties=ground)
    fdtd.AddLumpedPort(1, 50, [FEED_X_MM, 0, 0], [FEED_X_MM, 0, SUBSTRATE_T_MM], "z", 1.0,
                       priority=5, edges2grid="xy")
    for z_mm in PLANE_Z_MM:
        mesh.AddLine("z", [z_mm])
        dump = csx.AddDump(f"plane_{z_mm:g}mm", dump_type=10, file_type=1, frequency=[FREQUENCY_HZ])
        dump.AddBox([-PLANE_HALF_MM, -PLANE_HALF_MM, z_mm], [PLANE_HALF_MM, PLANE_HALF_MM, z_mm])
    mesh.SmoothMeshLines("all", AIR_CELL_MM, 1.4)
    nf2ff = fdtd.CreateNF2FFBox(frequency=[FREQUENCY_HZ])
    return fdtd, csx, nf2ff, mesh


def read_plane(path: str):
    """Frequency-domain E on a plane dump: Cartesian points (m) and E (V/m) as (P, 3)."""
    import h5py

    with h5py.File(path, "r") as f:
        x, y, z = (np.array(f["Mesh"][a]) for a in ("x", "y", "z"))
        fd = f["FieldData"]["FD"]
        real, imag = np.array(fd["f0_real"]), np.array(fd["f0_imag"])
    field = real + 1j * imag  # (3, nz, ny, nx) or (nx, ny, nz, 3): see below
    if field.shape[0] == 3 and field.ndim == 4:
        field = np.transpose(field, (3, 2, 1, 0))  # -> (nx, ny, nz, 3)
    scale = 1.0 if np.max(np.abs(x)) < 1.0 else 1e-3  # mesh in m or in drawing units (mm)
    gx, gy, gz = np.meshgrid(x * scale, y * scale, z * scale, indexing="ij")
    points = np.stack([gx.ravel(), gy.ravel(), gz.ravel()], axis=1)
    return points, field.reshape(-1, 3)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", default=os.path.join(os.path.dirname(__file__), "..", "tests", "fixtures",
                                                      "openems_patch_60g.h5"))
    parser.add_argument("--sim-path", default=os.path.join(tempfile.gettempdir(), "raptar_openems_patch"))
    parser.add_argument("--theta-step-deg", type=float, default=3.0)
    args = parser.parse_args()
    fdtd, csx, nf2ff, mesh = build(args.sim_path)
    cells = [len(mesh.GetLines(a)) for a in "xyz"]
    print(f"mesh {cells[0]} x {cells[1]} x {cells[2]} = {np.prod(cells)} cells")
    started = time.monotonic()
    fdtd.Run(args.sim_path, cleanup=True, verbose=0)
    solve_s = time.monotonic() - started
    theta = np.arange(0.0, 180.0 + 1e-9, args.theta_step_deg)
    phi = np.arange(0.0, 360.0 - 1e-9, args.theta_step_deg)
    result = nf2ff.CalcNF2FF(args.sim_path, FREQUENCY_HZ, theta, phi, center=[0, 0, 0], radius=1.0)
    planes = [read_plane(os.path.join(args.sim_path, f"plane_{z:g}mm.h5")) for z in PLANE_Z_MM]
    import h5py

    os.makedirs(os.path.dirname(os.path.abspath(args.out)), exist_ok=True)
    with h5py.File(args.out, "w") as out:
        out.attrs["frequency_hz"] = FREQUENCY_HZ
        out.attrs["time_convention"] = "exp(+j omega t) (openEMS)"
        out.attrs["model"] = (f"patch {PATCH_X_MM} x {PATCH_Y_MM} mm on {SUBSTRATE_T_MM} mm eps_r {SUBSTRATE_EPS_R}, "
                              f"ground {SUBSTRATE_MM} x {SUBSTRATE_MM} mm, lumped port at x = {FEED_X_MM} mm")
        out.attrs["cells"] = int(np.prod(cells))
        out.attrs["solve_s"] = solve_s
        out.attrs["nf2ff_radius_m"] = 1.0
        out.attrs["dmax"] = float(np.ravel(result.Dmax)[0])
        out.attrs["prad_w"] = float(np.ravel(result.Prad)[0])
        far = out.create_group("far_field")
        far["theta_deg"], far["phi_deg"] = theta, phi
        far["e_theta_v_per_m"] = np.asarray(result.E_theta[0])  # at r = 1 m, phase exp(-jkr) included
        far["e_phi_v_per_m"] = np.asarray(result.E_phi[0])
        for z_mm, (points, field) in zip(PLANE_Z_MM, planes, strict=True):
            group = out.create_group(f"plane_{z_mm:g}mm")
            group["points_m"] = points
            group["e_v_per_m"] = field
    print(f"solved in {solve_s:.0f} s; Dmax {10 * np.log10(np.ravel(result.Dmax)[0]):.2f} dBi; wrote {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
