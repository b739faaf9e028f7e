"""The spherical-wave expansion against the closed-form field of an electric dipole.

The oracle is the exact field of an infinitesimal dipole ``p`` at ``d`` (time factor
exp(-i omega t)), near field included:
``E(R) = e^{ikr} / (4 pi eps0) * (k^2 (n x p) x n / r + (3 n (n.p) - p) (1 / r^3 - i k / r^2))``
with ``r = |R - d|`` and ``n = (R - d) / r``; its radiated power is ``c^2 Z0 k^4 |p|^2 / (12 pi)``.
An offset dipole has no closed-form coefficients: they are projected from its closed-form far
field onto the expansion's far-field functions by quadrature, and the expansion's *near* field
(the Hankel-function radial parts, which the projection never used) is then compared with the
closed-form near field outside the minimum sphere.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import constants, special

from raptar_twin.errors import FieldModelError, ScenarioError
from raptar_twin.rf.spherical_waves import (
    FREE_SPACE_ADMITTANCE_S,
    SphericalWaveCoefficients,
    angular_step_deg,
    hertzian_dipole_coefficients,
    mode_count,
    mode_index,
    mode_patterns,
    mode_table,
    normalized_legendre,
    read_coefficients,
    truncation_order,
    wavenumber_rad_per_m,
    write_coefficients,
)

FREQUENCY_HZ = 60.5e9
C0 = 299_792_458.0
EPS0 = 1.0 / (constants.mu_0 * C0**2)
Z0 = constants.mu_0 * C0
K = 2.0 * math.pi * FREQUENCY_HZ / C0
P_DIPOLE = np.array([1e-12, 0.4e-12j, -0.3e-12])  # C m, elliptical: every m = -1, 0, 1 mode


def dipole_field(points_m: np.ndarray, moment: np.ndarray, at_m=(0.0, 0.0, 0.0)) -> np.ndarray:
    """Closed-form E (V/m, Cartesian) of a dipole ``moment`` at ``at_m``, at (P, 3) points."""
    rel = points_m - np.asarray(at_m, float)
    r = np.linalg.norm(rel, axis=1)[:, None]
    n = rel / r
    n_dot_p = (n * moment).sum(axis=1)[:, None]
    transverse = moment - n * n_dot_p  # (n x p) x n
    near = 3.0 * n * n_dot_p - moment
    return np.exp(1j * K * r) / (4.0 * math.pi * EPS0) * (
        K**2 * transverse / r + near * (1.0 / r**3 - 1j * K / r**2))


def to_spherical(field: np.ndarray, theta: np.ndarray, phi: np.ndarray) -> np.ndarray:
    """Cartesian vectors (P, 3) to (r, theta, phi) components at the directions."""
    st, ct, sp, cp = np.sin(theta), np.cos(theta), np.sin(phi), np.cos(phi)
    r_hat = np.stack([st * cp, st * sp, ct], axis=1)
    t_hat = np.stack([ct * cp, ct * sp, -st], axis=1)
    p_hat = np.stack([-sp, cp, np.zeros_like(phi)], axis=1)
    return np.stack([(field * u).sum(axis=1) for u in (r_hat, t_hat, p_hat)], axis=1)


def directions(count: int, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """Directions uniform on the sphere (no grid: nothing lines up with the quadrature)."""
    rng = np.random.default_rng(seed)
    return np.arccos(rng.uniform(-1.0, 1.0, count)), rng.uniform(0.0, 2.0 * math.pi, count)


def cartesian(r_m: float, theta: np.ndarray, phi: np.ndarray) -> np.ndarray:
    return r_m * np.stack([np.sin(theta) * np.cos(phi), np.sin(theta) * np.sin(phi),
                           np.cos(theta)], axis=1)


def quadrature(n_max: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Gauss-Legendre in cos(theta) x uniform phi: exact for products of modes up to 2N + 8."""
    x, w = np.polynomial.legendre.leggauss(n_max + 8)
    phi = np.arange(2 * n_max + 8) * (2.0 * math.pi / (2 * n_max + 8))
    theta_grid, phi_grid = np.meshgrid(np.arccos(x), phi, indexing="ij")
    weights = np.outer(w, np.full(phi.size, 2.0 * math.pi / phi.size))
    return theta_grid.ravel(), phi_grid.ravel(), weights.ravel()


def projected_coefficients(moment: np.ndarray, at_m, r0_m: float) -> SphericalWaveCoefficients:
    """Q_j = (1 / 4 pi) int K_j^* . F dOmega of the dipole's closed-form far-field pattern F."""
    n_max = truncation_order(r0_m, FREQUENCY_HZ)
    theta, phi, weights = quadrature(n_max)
    far_r_m = 1.0  # F = sqrt(4 pi eta) * lim r e^{-ikr} E; the limit taken in closed form:
    n = cartesian(far_r_m, theta, phi)
    transverse = moment - n * (n * moment).sum(axis=1)[:, None]
    phase = np.exp(-1j * K * (n @ np.asarray(at_m, float)))[:, None]
    e_far = K**2 / (4.0 * math.pi * EPS0) * transverse * phase
    pattern = math.sqrt(4.0 * math.pi * FREE_SPACE_ADMITTANCE_S) * to_spherical(
        e_far, theta, phi)[:, 1:]
    k_modes = mode_patterns(n_max, theta, phi)
    q = np.einsum("jcp,pc,p->j", k_modes.conj(), pattern, weights) / (4.0 * math.pi)
    return SphericalWaveCoefficients(FREQUENCY_HZ, r0_m, n_max, q)


def dipole_power_w(moment: np.ndarray) -> float:
    return C0**2 * Z0 * K**4 * float(np.sum(np.abs(moment) ** 2)) / (12.0 * math.pi)


def test_normalized_legendre_matches_scipy_without_the_condon_shortley_phase():
    theta = np.linspace(0.0, math.pi, 37)
    n_max = 30
    p, p_sin, dp = normalized_legendre(n_max, theta)
    for n in range(n_max + 1):
        for m in range(n + 1):
            scale = math.sqrt((2 * n + 1) / 2.0 * math.exp(
                math.lgamma(n - m + 1) - math.lgamma(n + m + 1)))
            expected = (-1.0) ** m * scale * special.lpmv(m, n, np.cos(theta))
            np.testing.assert_allclose(p[n, m], expected, atol=1e-9, err_msg=f"n={n} m={m}")
            inner = theta[1:-1]
            if m > 0:
                np.testing.assert_allclose(p_sin[n, m, 1:-1], expected[1:-1] / np.sin(inner),
                                           atol=1e-8, err_msg=f"n={n} m={m}")
    # the derivative against a central difference of the function itself
    h = 1e-6
    plus, _, _ = normalized_legendre(n_max, theta[1:-1] + h)
    minus, _, _ = normalized_legendre(n_max, theta[1:-1] - h)
    np.testing.assert_allclose(dp[:, :, 1:-1], (plus - minus) / (2 * h), atol=2e-5)


def test_the_far_field_functions_are_orthogonal_with_norm_4_pi():
    n_max = 6
    theta, phi, weights = quadrature(n_max)
    k_modes = mode_patterns(n_max, theta, phi)
    gram = np.einsum("icp,jcp,p->ij", k_modes.conj(), k_modes, weights)
    np.testing.assert_allclose(gram, 4.0 * math.pi * np.eye(mode_count(n_max)), atol=1e-10)


def test_mode_indexing_follows_hansen():
    s, m, n = mode_table(3)
    assert s.size == mode_count(3) == 30
    for j, (sj, mj, nj) in enumerate(zip(s, m, n), start=1):
        assert mode_index(int(sj), int(mj), int(nj)) == j
    assert (s[0], m[0], n[0]) == (1, -1, 1) and (s[-1], m[-1], n[-1]) == (2, 3, 3)


def test_hertzian_dipole_field_is_the_closed_form_from_near_to_far():
    q = hertzian_dipole_coefficients(P_DIPOLE, FREQUENCY_HZ)
    theta, phi = directions(300, seed=1)
    wavelength = 2.0 * math.pi / K
    for r_m in (wavelength / 20.0, wavelength / 2.0, 0.04, 0.5):  # reactive, 4 cm, far
        expected = to_spherical(dipole_field(cartesian(r_m, theta, phi), P_DIPOLE), theta, phi)
        got = q.e_field(r_m, theta, phi)
        scale = np.max(np.abs(expected))
        np.testing.assert_allclose(got, expected, atol=1e-10 * scale, err_msg=f"r={r_m}")


def test_hertzian_dipole_power_and_directivity():
    q = hertzian_dipole_coefficients(P_DIPOLE, FREQUENCY_HZ)
    assert q.radiated_power_w == pytest.approx(dipole_power_w(P_DIPOLE), rel=1e-12)
    z = hertzian_dipole_coefficients([0.0, 0.0, 2e-12], FREQUENCY_HZ)
    theta = np.linspace(0.0, math.pi, 91)
    np.testing.assert_allclose(z.directivity(theta, 0.3), 1.5 * np.sin(theta) ** 2, atol=1e-12)


def test_hertzian_closed_form_coefficients_equal_the_projection():
    closed = hertzian_dipole_coefficients(P_DIPOLE, FREQUENCY_HZ)
    projected = projected_coefficients(P_DIPOLE, (0.0, 0.0, 0.0), r0_m=0.0)
    expected = np.zeros(mode_count(projected.n_max), dtype=complex)
    expected[: closed.q.size] = closed.q
    np.testing.assert_allclose(projected.q, expected, atol=1e-10 * np.max(np.abs(closed.q)))


def test_an_offset_dipole_near_field_outside_its_minimum_sphere():
    offset_m = np.array([0.003, -0.004, 0.008])  # |d| = 9.4 mm
    r0_m = 0.010
    q = projected_coefficients(P_DIPOLE, offset_m, r0_m)
    assert q.n_max == math.ceil(K * r0_m) + 10
    # power is translation invariant: the projection kept all of it
    assert q.radiated_power_w == pytest.approx(dipole_power_w(P_DIPOLE), rel=1e-9)
    theta, phi = directions(400, seed=2)
    # N = ceil(k r0) + 10 leaves ~1e-5 of the field in the truncated modes from 2 r0 outwards
    # (4 cm is the paper's smallest radius); close to r0 they grow (1.2 r0: ~2e-2, measured)
    for r_m, tolerance in ((0.02, 5e-5), (0.04, 2e-5), (0.1, 2e-5), (1.0, 2e-5)):
        expected = to_spherical(dipole_field(cartesian(r_m, theta, phi), P_DIPOLE, offset_m),
                                theta, phi)
        got = q.e_field(r_m, theta, phi)
        error = np.max(np.abs(got - expected)) / np.max(np.abs(expected))
        assert error < tolerance, (r_m, error)
    near_r0 = q.e_field(1.2 * r0_m, theta, phi)
    exact = to_spherical(dipole_field(cartesian(1.2 * r0_m, theta, phi), P_DIPOLE, offset_m),
                         theta, phi)
    assert np.max(np.abs(near_r0 - exact)) / np.max(np.abs(exact)) > 1e-3  # not claimed exact
    # the far field, in directivity: |F|^2 / (2 P)
    z_hat = cartesian(1.0, theta, phi)
    transverse = P_DIPOLE - z_hat * (z_hat * P_DIPOLE).sum(axis=1)[:, None]
    expected_d = (4.0 * math.pi * K**4 / (4.0 * math.pi * EPS0) ** 2 * FREE_SPACE_ADMITTANCE_S
                  * np.sum(np.abs(transverse) ** 2, axis=1) / (2.0 * dipole_power_w(P_DIPOLE)))
    np.testing.assert_allclose(q.directivity(theta, phi), expected_d, atol=5e-5 * expected_d.max())


def test_fields_inside_the_minimum_sphere_are_refused():
    q = projected_coefficients(P_DIPOLE, (0.0, 0.0, 0.005), r0_m=0.006)
    with pytest.raises(FieldModelError, match="inside the minimum sphere"):
        q.e_field(np.array([0.01, 0.0059]), 0.5, 0.5)


def test_truncation_and_sampling_rules():
    k_r0 = wavenumber_rad_per_m(FREQUENCY_HZ) * 0.01
    assert truncation_order(0.01, FREQUENCY_HZ) == math.ceil(k_r0) + 10
    assert truncation_order(0.01, FREQUENCY_HZ, digits=4) == math.ceil(
        k_r0 + 1.8 * 4 ** (2 / 3) * k_r0 ** (1 / 3))
    assert truncation_order(0.0, FREQUENCY_HZ, n1=0) == 1
    assert angular_step_deg(23) == pytest.approx(7.5)


def test_coefficient_files_round_trip_and_bad_files_are_refused_in_one_line(tmp_path):
    q = projected_coefficients(P_DIPOLE, (0.0, 0.0, 0.004), r0_m=0.005)
    path = write_coefficients(tmp_path / "dut.npz", q)
    assert path.stat().st_mode & 0o777 == 0o644 & ~_umask()
    back = read_coefficients(path)
    assert (back.frequency_hz, back.r0_m, back.n_max) == (q.frequency_hz, q.r0_m, q.n_max)
    np.testing.assert_array_equal(back.q, q.q)
    (tmp_path / "text.npz").write_text("not an archive")
    for bad, field in ((tmp_path / "missing.npz", "file"), (tmp_path / "text.npz", "file")):
        with pytest.raises(ScenarioError) as info:
            read_coefficients(bad)
        assert info.value.field == field and "\n" not in str(info.value)
    np.savez(tmp_path / "short.npz", frequency_hz=FREQUENCY_HZ, r0_m=0.005, n_max=q.n_max,
             convention=np.asarray(str(np.load(path)["convention"])), q=q.q[:-2])
    with pytest.raises(ScenarioError) as info:
        read_coefficients(tmp_path / "short.npz")
    assert info.value.field == "q"


def _umask() -> int:
    import os

    mask = os.umask(0)
    os.umask(mask)
    return mask
