"""Spherical near-field to far-field against closed-form dipole arrays.

The source is an end-fire pair of x-directed Hertzian dipoles (a quarter wavelength apart along z,
fed 90 deg apart, so the beam points to +z), repeated half a wavelength apart along x: a broad
beam that is still 4.4 dB down at theta = 100 deg, i.e. a hard case for a truncated scan. Its
exact near field (every 1/r^n term) is sampled on spheres; the far field the transform gives is
compared with the closed-form array far field, ``sum_i a_i (p_i - n (n.p_i)) exp(-i k n.d_i)``,
and its directivity with a brute-force quadrature of that closed form. Neither oracle uses the
spherical-wave expansion.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from raptar_twin.errors import FieldModelError
from raptar_twin.rf.near_field_transform import NearFieldSamples, fit_far_field, fit_near_field, ludwig3
from raptar_twin.rf.spherical_waves import (
    SphericalWaveCoefficients,
    angular_step_deg,
    mode_count,
    truncation_order,
)

from .test_spherical_waves import FREQUENCY_HZ, K, dipole_field, to_spherical

WAVELENGTH_M = 2.0 * math.pi / K
R0_M = 0.004  # the array's elements lie within 2.2 mm of the origin
N_MAX = truncation_order(R0_M, FREQUENCY_HZ)
STEP_DEG = angular_step_deg(N_MAX)
MOMENT = np.array([1e-12, 0.0, 0.0])
SOURCES = [(x, z, amplitude) for x in (-WAVELENGTH_M / 4, WAVELENGTH_M / 4)
           for z, amplitude in ((WAVELENGTH_M / 8, 1.0), (-WAVELENGTH_M / 8, -1j))]


def array_near_field(points_m: np.ndarray) -> np.ndarray:
    return sum(a * dipole_field(points_m, MOMENT, (x, 0.0, z)) for x, z, a in SOURCES)


def array_far_field(theta: np.ndarray, phi: np.ndarray) -> np.ndarray:
    """Closed-form (E_theta, E_phi) far-field shape, arbitrary common scale."""
    n = np.stack([np.sin(theta) * np.cos(phi), np.sin(theta) * np.sin(phi), np.cos(theta)], axis=1)
    total = 0.0
    for x, z, a in SOURCES:
        transverse = MOMENT - n * (n @ MOMENT)[:, None]
        total = total + a * transverse * np.exp(-1j * K * (n @ np.array([x, 0.0, z])))[:, None]
    return to_spherical(total, theta, phi)[:, 1:]


def scan(radius_m: float, theta_max_deg: float, step_deg: float) -> NearFieldSamples:
    theta = np.radians(np.arange(0.0, theta_max_deg + 1e-9, step_deg))
    phi = np.radians(np.arange(0.0, 360.0 - 1e-9, step_deg))
    t, p = (a.ravel() for a in np.meshgrid(theta, phi, indexing="ij"))
    points = radius_m * np.stack([np.sin(t) * np.cos(p), np.sin(t) * np.sin(p), np.cos(t)], axis=1)
    e = to_spherical(array_near_field(points), t, p)
    return NearFieldSamples(FREQUENCY_HZ, radius_m, t, p, e[:, 1], e[:, 2])


def cuts() -> tuple[np.ndarray, np.ndarray]:
    """Directions of four phi cuts, 1 deg in theta."""
    t, p = np.meshgrid(np.radians(np.arange(0.0, 181.0)), np.radians([0.0, 45.0, 90.0, 135.0]), indexing="ij")
    return t.ravel(), p.ravel()


def relative_db(field: np.ndarray) -> np.ndarray:
    power = np.sum(np.abs(field) ** 2, axis=-1)
    return 10.0 * np.log10(np.maximum(power / power.max(), 1e-30))  # the x dipoles' nulls


@pytest.fixture(scope="module")
def full_sphere_fit():
    return fit_near_field(scan(0.04, 180.0, STEP_DEG), r0_m=R0_M)


def test_coefficients_survive_a_round_trip_through_samples():
    rng = np.random.default_rng(7)
    n_max = 6
    q = rng.normal(size=mode_count(n_max)) + 1j * rng.normal(size=mode_count(n_max))
    truth = SphericalWaveCoefficients(frequency_hz=FREQUENCY_HZ, r0_m=0.002, n_max=n_max, q=q)
    theta = np.radians(np.arange(0.0, 180.1, angular_step_deg(n_max)))
    phi = np.radians(np.arange(0.0, 359.9, angular_step_deg(n_max)))
    t, p = (a.ravel() for a in np.meshgrid(theta, phi, indexing="ij"))
    r = np.full(t.size, 0.03)
    r[::3] = 0.05  # the fit takes any radius per sample, as executed poses give them
    e = truth.e_field(r, t, p)
    fit = fit_near_field(NearFieldSamples(FREQUENCY_HZ, r, t, p, e[:, 1], e[:, 2]), r0_m=0.002, n_max=n_max)
    assert np.linalg.norm(fit.coefficients.q - q) / np.linalg.norm(q) < 1e-9
    assert fit.rank == fit.modes == mode_count(n_max)
    assert fit.residual_relative < 1e-12


def test_full_sphere_far_field_equals_the_closed_form(full_sphere_fit):
    t, p = cuts()
    truth_db = relative_db(array_far_field(t, p))
    fit_db = relative_db(full_sphere_fit.coefficients.far_field(t, p))
    beam = truth_db > -20.0
    assert np.max(np.abs(fit_db - truth_db)[beam]) < 0.01
    assert full_sphere_fit.valid_theta_max_deg == 180.0
    # phase too: the complex far field is the closed form times one constant
    truth = array_far_field(t, p).ravel()
    fitted = full_sphere_fit.coefficients.far_field(t, p).ravel()
    ratio = fitted[np.abs(truth) > 0.3 * np.abs(truth).max()] / truth[np.abs(truth) > 0.3 * np.abs(truth).max()]
    assert np.max(np.abs(ratio / ratio[0] - 1.0)) < 1e-6


def test_directivity_equals_a_quadrature_of_the_closed_form(full_sphere_fit):
    x, w = np.polynomial.legendre.leggauss(90)
    t, p = np.meshgrid(np.arccos(x), np.linspace(0.0, 2.0 * math.pi, 180, endpoint=False), indexing="ij")
    weights = np.repeat(w, 180) * (2.0 * math.pi / 180)
    power = np.sum(np.abs(array_far_field(t.ravel(), p.ravel())) ** 2, axis=1)
    boresight_power = np.sum(np.abs(array_far_field(np.array([0.0]), np.array([0.0]))) ** 2)
    directivity_boresight = 4.0 * math.pi * boresight_power / np.sum(power * weights)
    fitted = float(full_sphere_fit.coefficients.directivity(0.0, 0.0))
    assert 10 * math.log10(fitted) == pytest.approx(10 * math.log10(directivity_boresight), abs=0.01)
    assert 10 * math.log10(fitted) > 5.0  # the end-fire array does beam: about 6.7 dBi


@pytest.mark.parametrize("radius_m", [0.04, 0.15])
def test_truncated_scan_far_field_holds_inside_its_valid_region(radius_m):
    """theta <= 70.6 deg (the cell's hemisphere reach), sampled at 2/3 of the adequacy step."""
    fit = fit_near_field(scan(radius_m, 70.6, STEP_DEG / 1.5), r0_m=R0_M)
    expected_valid = fit.scan_theta_max_deg - math.degrees(math.asin(R0_M / radius_m))
    assert fit.valid_theta_max_deg == pytest.approx(expected_valid)
    assert fit.rank < fit.modes  # the unseen part of the sphere leaves modes undetermined
    t, p = cuts()
    truth_db = relative_db(array_far_field(t, p))
    fit_db = relative_db(fit.coefficients.far_field(t, p))
    inside = fit.valid(t) & (truth_db > -20.0)
    assert np.max(np.abs(fit_db - truth_db)[inside]) < 0.1
    assert not fit.valid(np.radians([80.0, 120.0])).any()


def test_far_fields_from_two_radii_agree_where_both_are_valid():
    near = fit_near_field(scan(0.04, 70.6, STEP_DEG / 1.5), r0_m=R0_M)
    far = fit_near_field(scan(0.15, 70.6, STEP_DEG / 1.5), r0_m=R0_M)
    t, p = cuts()
    both = near.valid(t) & far.valid(t) & (relative_db(array_far_field(t, p)) > -20.0)
    near_db = relative_db(near.coefficients.far_field(t, p))
    far_db = relative_db(far.coefficients.far_field(t, p))
    assert np.max(np.abs(near_db - far_db)[both]) < 0.05


def test_ludwig3_of_an_x_dipole_matches_its_closed_form():
    t, p = np.meshgrid(np.radians(np.arange(0.0, 91.0, 5.0)), np.radians(np.arange(0.0, 360.0, 15.0)), indexing="ij")
    t, p = t.ravel(), p.ravel()
    field = to_spherical(np.tile(MOMENT, (t.size, 1)), t, p)[:, 1:]  # an x dipole's far-field shape
    co, cross = ludwig3(field, p)
    scale = MOMENT[0]
    assert np.allclose(co, scale * (np.cos(t) * np.cos(p) ** 2 + np.sin(p) ** 2), atol=1e-24)
    assert np.allclose(cross, scale * (np.cos(t) - 1.0) * np.sin(p) * np.cos(p), atol=1e-24)


def test_refusals_are_one_line():
    samples = scan(0.04, 180.0, STEP_DEG)
    with pytest.raises(FieldModelError, match="inside the minimum sphere"):
        fit_near_field(samples, r0_m=0.05)
    sparse = scan(0.04, 180.0, 3 * STEP_DEG)
    with pytest.raises(FieldModelError, match=r"needs at least \d+"):
        fit_near_field(sparse, r0_m=R0_M)
    with pytest.raises(FieldModelError, match="e_theta_v_per_m is not all finite"):
        NearFieldSamples(FREQUENCY_HZ, 0.04, [0.1], [0.2], [np.nan], [0.0])
    with pytest.raises(FieldModelError, match="r0_m must be > 0"):
        fit_near_field(samples, r0_m=0.0)


def test_a_far_field_export_gives_the_near_field_at_any_radius_outside_r0():
    """A whole-sphere far field (as nf2ff or an .ffd gives it: r E, exp(ikr) removed) fixes the
    coefficients, and the expansion's near field at 1, 4 and 8 cm equals the array's exact one."""
    eps0 = 1.0 / (4e-7 * math.pi * 299_792_458.0**2)
    step = angular_step_deg(N_MAX) / 1.5
    t, p = (a.ravel() for a in np.meshgrid(np.radians(np.arange(0.0, 180.0 + 1e-9, step)),
                                           np.radians(np.arange(0.0, 360.0 - 1e-9, step)), indexing="ij"))
    r_e = K**2 / (4.0 * math.pi * eps0) * array_far_field(t, p)
    fit = fit_far_field(FREQUENCY_HZ, t, p, r_e[:, 0], r_e[:, 1], r0_m=R0_M)
    assert fit.residual_relative < 1e-9
    for radius_m in (0.01, 0.04, 0.08):
        tt, pp = (a.ravel() for a in np.meshgrid(np.radians(np.arange(0.0, 181.0, 7.0)),
                                                 np.radians(np.arange(0.0, 360.0, 11.0)), indexing="ij"))
        points = radius_m * np.stack([np.sin(tt) * np.cos(pp), np.sin(tt) * np.sin(pp), np.cos(tt)], axis=1)
        exact = to_spherical(array_near_field(points), tt, pp)
        model = fit.coefficients.e_field(radius_m, tt, pp)
        assert np.max(np.abs(model - exact)) < 1e-6 * np.max(np.abs(exact)), radius_m
