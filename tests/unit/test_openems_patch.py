"""The spherical-wave expansion against an independent full-wave solver (openEMS FDTD).

``tools/openems_patch.py`` simulated a 60.5 GHz microstrip patch in openEMS and stored, from one
run, openEMS's own nf2ff far field over the whole sphere and the FDTD near field on two planes at
z = 10 and 20 mm (``tests/fixtures/openems_patch_60g.h5``). The expansion is built from the far
field alone; its near field is then compared with the FDTD's, which the expansion never saw.
Beside it, the project's older field model (the far-field pattern scaled by 1/r from the DUT's
origin) is scored on the same points, so what the expansion adds close in is a number.

The extended test reruns openEMS where it is installed and checks that the shipped fixture is
what the script produces.
"""

from __future__ import annotations

import math
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest

from raptar_twin.rf.near_field_transform import fit_far_field

h5py = pytest.importorskip("h5py")

FIXTURE = Path(__file__).resolve().parents[1] / "fixtures" / "openems_patch_60g.h5"
SCRIPT = Path(__file__).resolve().parents[2] / "tools" / "openems_patch.py"
R0_M = 0.0023  # the 3 x 3 mm ground's half-diagonal, with the substrate's thickness
PLANES = ("plane_10mm", "plane_20mm")
BEAM_DB = -20.0


def _spherical(points_m: np.ndarray):
    r = np.linalg.norm(points_m, axis=1)
    return r, np.arccos(np.clip(points_m[:, 2] / r, -1.0, 1.0)), np.arctan2(points_m[:, 1], points_m[:, 0])


def _to_cartesian(e_sph: np.ndarray, theta: np.ndarray, phi: np.ndarray) -> np.ndarray:
    st, ct, sp, cp = np.sin(theta), np.cos(theta), np.sin(phi), np.cos(phi)
    r_hat = np.stack([st * cp, st * sp, ct], axis=1)
    t_hat = np.stack([ct * cp, ct * sp, -st], axis=1)
    p_hat = np.stack([-sp, cp, np.zeros_like(phi)], axis=1)
    return e_sph[:, 0:1] * r_hat + e_sph[:, 1:2] * t_hat + e_sph[:, 2:3] * p_hat


@pytest.fixture(scope="module")
def solved():
    if not FIXTURE.exists():
        pytest.skip(f"{FIXTURE.name} not shipped")
    return expansion_from_fixture()


def expansion_from_fixture():
    """The expansion fitted to the fixture's far field; the planes; openEMS's Dmax; k."""
    with h5py.File(FIXTURE, "r") as f:
        frequency_hz = float(f.attrs["frequency_hz"])
        assert "exp(+j omega t)" in str(f.attrs["time_convention"])
        radius_m = float(f.attrs["nf2ff_radius_m"])
        theta = np.radians(np.array(f["far_field/theta_deg"]))
        phi = np.radians(np.array(f["far_field/phi_deg"]))
        e_theta, e_phi = (np.array(f[f"far_field/{c}"]) for c in ("e_theta_v_per_m", "e_phi_v_per_m"))
        planes = {name: (np.array(f[f"{name}/points_m"]), np.array(f[f"{name}/e_v_per_m"])) for name in PLANES}
        dmax = float(f.attrs["dmax"])
    k = 2.0 * math.pi * frequency_hz / 299_792_458.0
    t, p = (a.ravel() for a in np.meshgrid(theta, phi, indexing="ij"))
    # openEMS: E = pattern exp(-jkr) / r in exp(+j omega t); the expansion's convention is
    # exp(-i omega t), i.e. the complex conjugate of the same phasor.
    to_pattern = radius_m * np.exp(1j * k * radius_m)
    r_e_theta = np.conj(e_theta.reshape(-1) * to_pattern)
    r_e_phi = np.conj(e_phi.reshape(-1) * to_pattern)
    fit = fit_far_field(frequency_hz, t, p, r_e_theta, r_e_phi, r0_m=R0_M)
    return fit, planes, dmax, k


def _plane_errors_db(fit, points_m, fdtd_e, k):
    r, theta, phi = _spherical(points_m)
    model = _to_cartesian(fit.coefficients.e_field(r, theta, phi), theta, phi)
    exact = np.conj(fdtd_e)
    exact_db = 20.0 * np.log10(np.linalg.norm(exact, axis=1))
    model_db = 20.0 * np.log10(np.linalg.norm(model, axis=1))
    # the older model: the far-field pattern in the point's direction from the origin, times 1/r
    far = fit.coefficients.far_field(theta, phi)
    scale = k / math.sqrt(1.0 / (4e-7 * math.pi * 299_792_458.0)) / (k * r) / math.sqrt(4.0 * math.pi)
    pattern_db = 20.0 * np.log10(np.linalg.norm(far, axis=1) * scale)
    beam = exact_db > exact_db.max() + BEAM_DB
    return model_db - exact_db, pattern_db - exact_db, beam


def test_the_far_field_is_fitted_by_the_expansion(solved):
    fit, _, dmax, _ = solved
    # 1.1 % of the far field is not in N = 13 modes: FDTD noise and the nf2ff box's staggered
    # E/H sampling; more modes fit it better and predict the 10 mm plane worse (N = 18: 2.2 dB)
    assert fit.residual_relative < 0.02
    directivity_db = 10.0 * math.log10(float(np.max(fit.coefficients.directivity(
        *np.meshgrid(np.radians(np.arange(0, 181, 1.0)), np.radians(np.arange(0, 360, 2.0)), indexing="ij")))))
    assert directivity_db == pytest.approx(10.0 * math.log10(dmax), abs=0.1)


#: Worst |SWE - FDTD| over the -20 dB region, measured: 0.71 dB at 10 mm, 0.37 dB at 20 mm
#: (a common -0.19 / -0.22 dB level offset included). 10 mm is 2 wavelengths, half the cell's
#: closest scan radius; the expansion misses the 0.5 dB aim there and the bound says so.
SWE_LIMIT_DB = {"plane_10mm": 0.8, "plane_20mm": 0.5}


@pytest.mark.parametrize("plane", PLANES)
def test_the_expansion_predicts_the_fdtd_near_field(solved, plane):
    fit, planes, _, k = solved
    swe_error_db, pattern_error_db, beam = _plane_errors_db(fit, *planes[plane], k)
    assert beam.sum() > 100
    assert np.max(np.abs(swe_error_db[beam])) < SWE_LIMIT_DB[plane]
    # and it beats the older pattern x 1/r model on the same points (0.69 -> 0.28 dB rms at 10 mm)
    assert np.sqrt(np.mean(swe_error_db[beam] ** 2)) < np.sqrt(np.mean(pattern_error_db[beam] ** 2))
    # the older model is reported, not judged: docs/physics.md quotes these numbers
    print(f"{plane}: SWE max {np.max(np.abs(swe_error_db[beam])):.3f} dB rms "
          f"{np.sqrt(np.mean(swe_error_db[beam] ** 2)):.3f} dB; pattern x 1/r max "
          f"{np.max(np.abs(pattern_error_db[beam])):.3f} dB rms {np.sqrt(np.mean(pattern_error_db[beam] ** 2)):.3f} dB")


@pytest.mark.extended
@pytest.mark.skipif(not (shutil.which("openEMS") or Path("/usr/bin/openEMS").exists()), reason="openEMS not installed")
def test_the_fixture_is_what_openems_gives(tmp_path):
    out = tmp_path / "patch.h5"
    subprocess.run(["/usr/bin/python3", str(SCRIPT), "--out", str(out), "--sim-path", str(tmp_path / "sim")],
                   check=True, timeout=3600, env={"MPLBACKEND": "Agg", "PATH": "/usr/bin:/bin"})
    with h5py.File(out, "r") as new, h5py.File(FIXTURE, "r") as shipped:
        for name in ("far_field/e_theta_v_per_m", "plane_10mm/e_v_per_m"):
            np.testing.assert_allclose(np.array(new[name]), np.array(shipped[name]), rtol=1e-3, atol=1e-6 * np.abs(np.array(shipped[name])).max())
