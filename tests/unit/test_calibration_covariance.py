"""The calibration's reported covariance against the posterior it claims to summarize.

The probe-DUT distance is seen through a standing wave, so the fit can have several branches the
data tell apart poorly. The reported covariance about the chosen branch must then be the second
moment of the whole posterior about that branch (its own curvature plus the other branches,
each as likely as its chi-square says), not the chosen mode's curvature alone. The oracle here is
that posterior integrated by brute force on a grid, from a two-well chi-square surface written
in the test: exp(-chi2(theta) / (2 s^2)) with chi2 the lower of the two wells.
"""

from __future__ import annotations

import numpy as np
import pytest

from raptar_twin.studies.calibrate import posterior_covariance

BRANCH_STEP = np.array([2.5, 0.3])  # the second branch: half a wavelength in z, a little level
N_RESIDUALS = 40
S2 = 1.3  # residual variance of the chosen fit (whitened residuals: 1 when the noise model holds)


def _problem(seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    jacobian = rng.normal(size=(N_RESIDUALS, 2))
    residuals = rng.normal(size=N_RESIDUALS)
    residuals *= np.sqrt(S2 * (N_RESIDUALS - 2) / float(residuals @ residuals))
    return residuals, jacobian


def _brute_force_second_moment(jacobian: np.ndarray, chi2_min: float, delta_chi2: float,
                               chosen: np.ndarray, other: np.ndarray) -> np.ndarray:
    """E[(theta - chosen)(theta - chosen)^T] under exp(-chi2 / 2 s^2), integrated on a grid."""
    h = jacobian.T @ jacobian
    z = np.arange(-2.0, 4.5, 0.004)
    c = np.arange(-1.7, 2.0, 0.004)
    zz, cc = np.meshgrid(z, c, indexing="ij")
    theta = np.stack([zz, cc], axis=-1)

    def well(center: np.ndarray, depth: float) -> np.ndarray:
        d = theta - center
        return depth + np.einsum("...i,ij,...j->...", d, h, d)

    chi2 = np.minimum(well(chosen, chi2_min), well(other, chi2_min + delta_chi2))
    density = np.exp(-(chi2 - chi2_min) / (2.0 * S2))
    d = (theta - chosen).reshape(-1, 2)
    w = density.ravel()
    return (d.T * w) @ d / w.sum()


@pytest.mark.parametrize("delta_chi2", [0.0, S2, 2.0 * S2, 6.0 * S2])
def test_covariance_is_the_posterior_second_moment_about_the_chosen_branch(delta_chi2):
    residuals, jacobian = _problem()
    chosen = np.zeros(2)
    other = chosen + BRANCH_STEP
    chi2_min = float(residuals @ residuals)
    fits = [(chi2_min, chosen), (chi2_min + delta_chi2, other)]
    cov, s2 = posterior_covariance(residuals, jacobian, fits, chosen)
    assert s2 == pytest.approx(S2, rel=1e-12)
    truth = _brute_force_second_moment(jacobian, chi2_min, delta_chi2, chosen, other)
    np.testing.assert_allclose(cov, truth, rtol=0.01, atol=1e-4)


def test_tied_branches_give_a_standard_error_that_spans_them():
    residuals, jacobian = _problem(1)
    chosen = np.zeros(2)
    chi2 = float(residuals @ residuals)
    tied = [(chi2, chosen), (chi2, chosen + BRANCH_STEP)]
    alone = [(chi2, chosen)]
    cov_tied, _ = posterior_covariance(residuals, jacobian, tied, chosen)
    cov_alone, _ = posterior_covariance(residuals, jacobian, alone, chosen)
    sd_z_tied = float(np.sqrt(cov_tied[0, 0]))
    sd_z_alone = float(np.sqrt(cov_alone[0, 0]))
    # two equally likely branches 2.5 mm apart: the second moment about either is half the
    # squared distance plus the curvature term, so the standard error is at least 2.5/sqrt(2)
    assert sd_z_tied >= BRANCH_STEP[0] / np.sqrt(2.0)
    assert sd_z_tied == pytest.approx(np.sqrt(cov_alone[0, 0] + BRANCH_STEP[0] ** 2 / 2.0),
                                      rel=1e-12)
    # one branch: the curvature alone, s^2 (J^T J)^-1, far below the branch distance
    np.testing.assert_allclose(cov_alone, S2 * np.linalg.inv(jacobian.T @ jacobian),
                               rtol=1e-12)
    assert sd_z_alone < 0.1 * BRANCH_STEP[0]


def test_an_unlikely_branch_adds_nothing_measurable():
    residuals, jacobian = _problem(2)
    chosen = np.zeros(2)
    chi2 = float(residuals @ residuals)
    far = [(chi2, chosen), (chi2 + 200.0 * S2, chosen + BRANCH_STEP)]
    cov, _ = posterior_covariance(residuals, jacobian, far, chosen)
    np.testing.assert_allclose(cov, S2 * np.linalg.inv(jacobian.T @ jacobian), rtol=1e-9)
