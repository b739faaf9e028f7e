"""Spherical near-field to far-field: the DUT's spherical-wave coefficients from sampled E.

The tangential field (E_theta, E_phi) sampled at points outside the DUT's minimum sphere is fitted
by least squares to the expansion of :mod:`raptar_twin.rf.spherical_waves`, truncated at N. Least
squares rather than the textbook FFT-and-quadrature transform because a robotic cell samples
where its poses land, not on an exact equiangular grid, and the radius may differ from point to
point; on a full equiangular grid both give the same coefficients.

A hemisphere scan (theta <= theta_max < 180 deg) does not determine every mode: the fit keeps only
the singular values above ``rcond`` times the largest (a truncated-SVD, minimum-norm solution) and
says how many it kept. Its far field is then meaningful only in the directions the scan saw, less
the part of the minimum sphere that radiates past the scan's edge: ``theta <= theta_max -
asin(r0 / r)`` (the standard truncation rule of thumb for a spherical scan, e.g. Hansen 1988,
ch. 4 on truncated scans); :attr:`NearFieldTransform.valid_theta_max_deg` is that angle, and
docs/physics.md records how well the rule holds for the test sources.

The probe is ideal here (the samples are the field itself); probe correction, which needs the
probe's own receiving coefficients, comes on top of this fit.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from raptar_twin.errors import FieldModelError
from raptar_twin.rf.spherical_waves import (
    FREE_SPACE_ADMITTANCE_S,
    SphericalWaveCoefficients,
    mode_count,
    mode_fields,
    mode_patterns,
    truncation_order,
    wavenumber_rad_per_m,
)

#: Singular values below this fraction of the largest are dropped from the fit by default.
DEFAULT_RCOND = 1e-6


@dataclass(frozen=True, eq=False)
class NearFieldSamples:
    """Complex tangential E (V/m, peak, exp(-i omega t)) at points given in spherical coordinates
    about the DUT's origin; every array has one entry per sample."""

    frequency_hz: float
    radius_m: np.ndarray
    theta_rad: np.ndarray
    phi_rad: np.ndarray
    e_theta_v_per_m: np.ndarray
    e_phi_v_per_m: np.ndarray

    def __post_init__(self) -> None:
        arrays = np.broadcast_arrays(
            *(np.asarray(a, dtype=float).ravel() for a in (self.radius_m, self.theta_rad, self.phi_rad)),
            *(np.asarray(a, dtype=complex).ravel() for a in (self.e_theta_v_per_m, self.e_phi_v_per_m)))
        names = ("radius_m", "theta_rad", "phi_rad", "e_theta_v_per_m", "e_phi_v_per_m")
        for name, values in zip(names, arrays, strict=True):
            if not np.all(np.isfinite(values)):
                raise FieldModelError(f"near-field samples: {name} is not all finite")
            object.__setattr__(self, name, np.array(values))
        if not (math.isfinite(self.frequency_hz) and self.frequency_hz > 0):
            raise FieldModelError(f"near-field samples: frequency_hz must be > 0, got {self.frequency_hz!r}")
        if np.any(self.radius_m <= 0):
            raise FieldModelError("near-field samples: radius_m must be > 0 at every sample")

    @property
    def count(self) -> int:
        return int(self.radius_m.size)


@dataclass(frozen=True, eq=False)
class NearFieldTransform:
    """The fitted coefficients and what the fit can vouch for."""

    coefficients: SphericalWaveCoefficients
    residual_relative: float  # ||E - E_fit|| / ||E|| over the samples
    rank: int  # singular values kept of ``modes``
    modes: int
    scan_theta_max_deg: float
    valid_theta_max_deg: float  # far-field directions the scan supports: theta <= this

    @property
    def residual_db(self) -> float:
        return 20.0 * math.log10(max(self.residual_relative, 1e-300))

    def valid(self, theta_rad) -> np.ndarray:
        """True where a far-field direction lies in the region the scan supports."""
        return np.degrees(np.asarray(theta_rad, dtype=float)) <= self.valid_theta_max_deg + 1e-9


def fit_near_field(samples: NearFieldSamples, *, r0_m: float, n_max: int | None = None,
                   rcond: float = DEFAULT_RCOND) -> NearFieldTransform:
    """Least-squares spherical-wave coefficients of the sampled field (ideal probe).

    ``n_max`` defaults to Hansen's truncation for the minimum sphere ``r0_m``. Refuses samples
    inside the minimum sphere and fewer equations than unknowns.
    """
    if not (math.isfinite(r0_m) and r0_m > 0):
        raise FieldModelError(f"minimum-sphere radius r0_m must be > 0, got {r0_m!r}")
    n_max = truncation_order(r0_m, samples.frequency_hz) if n_max is None else int(n_max)
    if n_max < 1:
        raise FieldModelError(f"n_max must be >= 1, got {n_max}")
    if float(samples.radius_m.min()) <= r0_m:
        raise FieldModelError(f"a sample at r = {float(samples.radius_m.min()):g} m is inside the minimum sphere "
                              f"r0 = {r0_m:g} m: the expansion does not hold there")
    modes = mode_count(n_max)
    # A scan of the cap theta <= theta_max sees about that cap's share of the sphere's degrees of
    # freedom; fewer equations than that cannot even pin the modes the scan does see.
    cap_share = (1.0 - math.cos(float(samples.theta_rad.max()))) / 2.0
    needed = math.ceil(cap_share * modes / 2.0)
    if samples.count < needed:
        raise FieldModelError(f"{samples.count} samples for N = {n_max} over theta <= "
                              f"{math.degrees(float(samples.theta_rad.max())):.1f} deg; that cap needs at least "
                              f"{needed} (steps of {180.0 / (n_max + 1):.2f} deg)")
    k = wavenumber_rad_per_m(samples.frequency_hz)
    fields = mode_fields(n_max, k * samples.radius_m, samples.theta_rad, samples.phi_rad)
    scale = k / math.sqrt(FREE_SPACE_ADMITTANCE_S)
    # rows: every sample's E_theta, then every sample's E_phi; columns: modes
    system = scale * np.concatenate([fields[:, 1, :].T, fields[:, 2, :].T], axis=0)
    measured = np.concatenate([samples.e_theta_v_per_m, samples.e_phi_v_per_m])
    # Columns scaled to unit norm: near the minimum sphere the high-degree Hankel functions are
    # orders of magnitude larger than the low ones, and rcond must judge the geometry, not units.
    column_norm = np.linalg.norm(system, axis=0)
    column_norm[column_norm == 0] = 1.0
    solution, _, rank, _ = np.linalg.lstsq(system / column_norm, measured, rcond=rcond)
    q = solution / column_norm
    fitted = system @ q
    residual = float(np.linalg.norm(measured - fitted) / max(np.linalg.norm(measured), 1e-300))
    theta_max_deg = float(np.degrees(samples.theta_rad.max()))
    edge_deg = math.degrees(math.asin(min(1.0, r0_m / float(samples.radius_m.min()))))
    valid_deg = 180.0 if theta_max_deg >= 180.0 - 1e-9 else max(0.0, theta_max_deg - edge_deg)
    return NearFieldTransform(
        coefficients=SphericalWaveCoefficients(frequency_hz=samples.frequency_hz, r0_m=r0_m, n_max=n_max, q=q),
        residual_relative=residual, rank=int(rank), modes=modes,
        scan_theta_max_deg=theta_max_deg, valid_theta_max_deg=valid_deg)


def ludwig3(far_field: np.ndarray, phi_rad) -> tuple[np.ndarray, np.ndarray]:
    """Ludwig's third definition, co-polar along x at boresight: (co, cross) from (K_theta, K_phi).

    ``co = K_theta cos(phi) - K_phi sin(phi)``, ``cross = K_theta sin(phi) + K_phi cos(phi)``.
    """
    phi = np.asarray(phi_rad, dtype=float)
    k_theta, k_phi = far_field[..., 0], far_field[..., 1]
    return (k_theta * np.cos(phi) - k_phi * np.sin(phi), k_theta * np.sin(phi) + k_phi * np.cos(phi))


def fit_far_field(frequency_hz: float, theta_rad, phi_rad, r_e_theta_v, r_e_phi_v, *, r0_m: float,
                  n_max: int | None = None, rcond: float = DEFAULT_RCOND) -> NearFieldTransform:
    """Spherical-wave coefficients of a far field given as ``r E`` (V, peak, exp(-i omega t)) with
    the outgoing phase ``exp(ikr)`` removed, as far-field exports (nf2ff, .ffd) give it.

    From ``E -> k / sqrt(eta) exp(ikr) / (kr) (1 / sqrt(4 pi)) sum Q K``:
    ``sum Q K = sqrt(4 pi eta) r E exp(-ikr)``. A far field over the whole sphere fixes every
    mode up to N (the far-field functions are orthogonal there), so the expansion then gives the
    field at any radius outside the minimum sphere.
    """
    theta, phi = (np.asarray(a, dtype=float).ravel() for a in (theta_rad, phi_rad))
    far = [np.asarray(a, dtype=complex).ravel() for a in (r_e_theta_v, r_e_phi_v)]
    if not all(np.all(np.isfinite(a)) for a in (theta, phi, *far)):
        raise FieldModelError("far-field samples are not all finite")
    if not (math.isfinite(r0_m) and r0_m > 0):
        raise FieldModelError(f"minimum-sphere radius r0_m must be > 0, got {r0_m!r}")
    n_max = truncation_order(r0_m, frequency_hz) if n_max is None else int(n_max)
    patterns = mode_patterns(n_max, theta, phi)
    system = np.concatenate([patterns[:, 0, :].T, patterns[:, 1, :].T], axis=0)
    measured = math.sqrt(4.0 * math.pi * FREE_SPACE_ADMITTANCE_S) * np.concatenate(far)
    q, _, rank, _ = np.linalg.lstsq(system, measured, rcond=rcond)
    residual = float(np.linalg.norm(measured - system @ q) / max(np.linalg.norm(measured), 1e-300))
    theta_max_deg = float(np.degrees(theta.max()))
    return NearFieldTransform(
        coefficients=SphericalWaveCoefficients(frequency_hz=frequency_hz, r0_m=r0_m, n_max=n_max, q=q),
        residual_relative=residual, rank=int(rank), modes=mode_count(n_max),
        scan_theta_max_deg=theta_max_deg, valid_theta_max_deg=theta_max_deg)
