"""Spherical-wave expansion (SWE) of a radiated field, in Hansen's power-normalized convention.

Convention (J. E. Hansen (ed.), "Spherical Near-Field Antenna Measurements", IEE 1988, ch. 2 and
appendix A1), stated here because every sign below depends on it:

- time factor ``exp(-i omega t)``; outgoing waves use ``h_n^(1)(kr) ~ (-i)^(n+1) exp(ikr) / (kr)``;
- ``E(r) = k / sqrt(eta) * sum_j Q_j F_j^(3)(r)`` with ``eta = 1 / Z0`` the medium's *admittance*
  (Hansen's symbol), so ``Q`` is in sqrt(W) and the radiated power is ``0.5 * sum |Q_j|^2``;
- single index ``j = 2 (n (n + 1) + m - 1) + s``, s = 1 (TE) and 2 (TM), n = 1..N, m = -n..n;
- normalized associated Legendre functions ``Pbar_n^|m|(cos theta)`` with
  ``int_{-1}^{1} Pbar^2 dx = 1`` and *no* Condon-Shortley phase; the factor ``(-m/|m|)^m``
  (``(-1)^m`` for m > 0, else 1) carries the sign instead.

The far-field pattern ``K_j`` follows Hansen's definition,
``E -> k / sqrt(eta) * exp(ikr) / (kr) * (1 / sqrt(4 pi)) * sum_j Q_j K_j(theta, phi)``, so that
``int |K_j|^2 dOmega = 4 pi`` and the directivity is ``|sum Q_j K_j|^2 / sum |Q_j|^2``.

Truncation: a source inside a sphere of radius r0 (the minimum sphere) is described by modes up
to ``N = ceil(k r0) + n1`` (Hansen's rule; n1 = 10 here), or, given a number of correct digits,
by the excess-bandwidth formula ``N = k r0 + 1.8 digits^(2/3) (k r0)^(1/3)`` (Song and Chew, IEEE
Microwave Wireless Compon. Lett. 11(7), 2001). docs/physics.md ("Spherical-wave expansion")
states what is checked against what.
"""

from __future__ import annotations

import io
import math
import zipfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from scipy import constants, special

from raptar_twin.errors import FieldModelError, ScenarioError
from raptar_twin.files import write_bytes_atomic
from raptar_twin.rf.config import SPEED_OF_LIGHT_M_PER_S

CONVENTION = "hansen1988 power-normalized Q_smn, exp(-i omega t), j = 2(n(n+1)+m-1)+s"
FREE_SPACE_IMPEDANCE_OHM = constants.mu_0 * SPEED_OF_LIGHT_M_PER_S
FREE_SPACE_ADMITTANCE_S = 1.0 / FREE_SPACE_IMPEDANCE_OHM
EPSILON_0_F_PER_M = 1.0 / (constants.mu_0 * SPEED_OF_LIGHT_M_PER_S**2)
# Hansen's n1: with N = ceil(k r0) + 10 the truncated modes of a dipole 9.4 mm off the origin
# (r0 = 10 mm, 60.5 GHz) carry 1e-5 of its field from 2 r0 outwards (tests/unit/test_spherical_waves).
DEFAULT_N1 = 10
# Points per block when evaluating: keeps the (modes x 3 x points) complex block near 64 MB.
_BLOCK_ELEMENTS = 4_000_000


def wavenumber_rad_per_m(frequency_hz: float) -> float:
    """Free-space wavenumber k = 2 pi f / c."""
    return 2.0 * math.pi * frequency_hz / SPEED_OF_LIGHT_M_PER_S


def mode_count(n_max: int) -> int:
    """Number of (s, m, n) modes up to degree N: J = 2 N (N + 2)."""
    return 2 * n_max * (n_max + 2)


def mode_index(s: int, m: int, n: int) -> int:
    """Hansen's single index j = 2 (n (n + 1) + m - 1) + s (1-based; array position is j - 1)."""
    return 2 * (n * (n + 1) + m - 1) + s


def mode_table(n_max: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The (s, m, n) of every mode in j order, as three int arrays of length J."""
    n = np.concatenate([np.full(2 * (2 * d + 1), d) for d in range(1, n_max + 1)]).astype(int)
    m = np.concatenate([np.repeat(np.arange(-d, d + 1), 2) for d in range(1, n_max + 1)]).astype(int)
    s = np.tile([1, 2], n.size // 2)
    return s, m, n


def truncation_order(r0_m: float, frequency_hz: float, *, n1: int = DEFAULT_N1,
                     digits: float | None = None) -> int:
    """Highest degree N needed for a source inside the minimum sphere of radius ``r0_m``.

    ``N = ceil(k r0) + n1`` (Hansen 1988, ch. 2), or with ``digits`` the excess-bandwidth formula
    ``ceil(k r0 + 1.8 digits^(2/3) (k r0)^(1/3))``. Always at least 1.
    """
    kr0 = wavenumber_rad_per_m(frequency_hz) * r0_m
    if digits is None:
        return max(1, math.ceil(kr0) + n1)
    return max(1, math.ceil(kr0 + 1.8 * digits ** (2.0 / 3.0) * kr0 ** (1.0 / 3.0)))


def angular_step_deg(n_max: int) -> float:
    """Largest theta and phi step that resolves modes up to degree N: 180 / (N + 1) degrees.

    Sampling theorem of the expansion: the field on a sphere is band-limited to |m| <= N in phi
    and to degree N in theta, so 2N + 1 samples per full circle are needed (Hansen 1988, ch. 4);
    360 / (2N + 2) keeps one sample in hand and puts samples on both poles of a theta grid.
    """
    return 180.0 / (n_max + 1)


def normalized_legendre(n_max: int, theta_rad: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``Pbar_n^m(cos theta)``, ``Pbar_n^m / sin theta`` and ``d Pbar_n^m / d theta`` for m >= 0.

    Arrays of shape (N + 1, N + 1, points) indexed [n, m] (zero where m > n; the middle array is
    zero for m = 0, where it is never needed). The column recursion in n at fixed m (stable in
    the normalized form to well beyond n = 60) runs once seeded with ``sin^m`` and once with
    ``sin^(m-1)``: the second gives ``Pbar / sin`` without dividing by zero at the poles, and the
    derivative follows from it with no singular division either.
    """
    theta = np.asarray(theta_rad, dtype=float).ravel()
    x, u = np.cos(theta), np.sin(theta)
    p = np.zeros((n_max + 1, n_max + 1, theta.size))
    p_sin = np.zeros_like(p)
    seed = 1.0 / math.sqrt(2.0)
    for m in range(n_max + 1):
        if m > 0:
            seed *= math.sqrt((2 * m + 1) / (2 * m))
            _legendre_column(p_sin, m, seed * u ** (m - 1), x)
        _legendre_column(p, m, seed * u**m, x)
    dp = np.zeros_like(p)
    n = np.arange(n_max + 1)
    dp[1:, 0] = -np.sqrt(n[1:, None] * (n[1:, None] + 1)) * p[1:, 1]
    for m in range(1, n_max + 1):
        nn = n[m:, None]
        lower = np.zeros_like(p_sin[m:, m])
        lower[1:] = p_sin[m:-1, m]
        dp[m:, m] = nn * x * p_sin[m:, m] - np.sqrt((nn**2 - m**2) * (2 * nn + 1) / (2 * nn - 1)) * lower
    return p, p_sin, dp


def _legendre_column(out: np.ndarray, m: int, start: np.ndarray, x: np.ndarray) -> None:
    """Fill ``out[n, m]`` for n = m..N from ``out[m, m] = start`` by the three-term recursion."""
    n_max = out.shape[0] - 1
    out[m, m] = start
    if m + 1 <= n_max:
        out[m + 1, m] = math.sqrt(2 * m + 3) * x * start
    for n in range(m + 2, n_max + 1):
        a = math.sqrt((4 * n * n - 1) / (n * n - m * m))
        b = math.sqrt(((n - 1) ** 2 - m * m) / (4 * (n - 1) ** 2 - 1))
        out[n, m] = a * (x * out[n - 1, m] - b * out[n - 2, m])


def _angular_parts(n_max: int, theta: np.ndarray, phi: np.ndarray) -> tuple[np.ndarray, ...]:
    """Per mode (j order): the normalization with its sign, and the angular factors.

    Returns ``norm`` (J, 1), ``p``, ``m_p_sin`` (i m Pbar / sin theta) and ``dp``, each (J, points)
    with ``exp(i m phi)`` folded in, for the formulas of Hansen (2.18)-(2.19).
    """
    _, m, n = mode_table(n_max)
    p, p_sin, dp = normalized_legendre(n_max, theta)
    am = np.abs(m)
    sign = np.where(m > 0, (-1.0) ** am, 1.0)
    norm = (sign / np.sqrt(2.0 * math.pi * n * (n + 1)))[:, None]
    eimp = np.exp(1j * m[:, None] * phi[None, :])
    return (norm, p[n, am] * eimp, 1j * m[:, None] * p_sin[n, am] * eimp, dp[n, am] * eimp)


def mode_fields(n_max: int, kr: np.ndarray, theta_rad: np.ndarray, phi_rad: np.ndarray) -> np.ndarray:
    """Outgoing wave functions ``F_j^(3)`` at the points, shape (J, 3, points): (r, theta, phi)."""
    kr, theta, phi = (np.asarray(a, dtype=float).ravel() for a in np.broadcast_arrays(kr, theta_rad, phi_rad))
    s, _, n = mode_table(n_max)
    norm, p, m_p_sin, dp = _angular_parts(n_max, theta, phi)
    degrees = np.arange(1, n_max + 1)[:, None]
    h = special.spherical_jn(degrees, kr) + 1j * special.spherical_yn(degrees, kr)
    dh = special.spherical_jn(degrees, kr, True) + 1j * special.spherical_yn(degrees, kr, True)
    z = h[n - 1]
    # (1/kr) d(kr h_n)/d(kr) = h_n / kr + h_n'
    rz = z / kr + dh[n - 1]
    te = (s == 1)[:, None]
    out = np.empty((s.size, 3, kr.size), dtype=complex)
    out[:, 0] = np.where(te, 0.0, (n * (n + 1))[:, None] * z / kr * p)
    out[:, 1] = np.where(te, z * m_p_sin, rz * dp)
    out[:, 2] = np.where(te, -z * dp, rz * m_p_sin)
    return norm[:, :, None] * out


def mode_patterns(n_max: int, theta_rad: np.ndarray, phi_rad: np.ndarray) -> np.ndarray:
    """Far-field functions ``K_j`` (Hansen A1.59-60) at the directions, shape (J, 2, points)."""
    theta, phi = (np.asarray(a, dtype=float).ravel() for a in np.broadcast_arrays(theta_rad, phi_rad))
    s, _, n = mode_table(n_max)
    norm, _, m_p_sin, dp = _angular_parts(n_max, theta, phi)
    te = (s == 1)[:, None]
    # sqrt(4 pi) * the r -> infinity limit of F with exp(ikr)/(kr) removed
    factor = (math.sqrt(4.0 * math.pi) * (-1j) ** np.where(s == 1, n + 1, n))[:, None] * norm
    out = np.empty((s.size, 2, theta.size), dtype=complex)
    out[:, 0] = np.where(te, m_p_sin, dp)
    out[:, 1] = np.where(te, -dp, m_p_sin)
    return factor[:, :, None] * out


def _blocks(count: int, n_max: int, components: int):
    step = max(1, _BLOCK_ELEMENTS // (mode_count(n_max) * components))
    for start in range(0, count, step):
        yield slice(start, min(count, start + step))


@dataclass(frozen=True, eq=False)
class SphericalWaveCoefficients:
    """A source as its Q_smn (``q[j - 1]``, sqrt(W)), inside its minimum sphere ``r0_m``.

    Truncated at ``n_max``, the field is as good as the truncation allows: with Hansen's
    N = ceil(k r0) + 10 the modes left out carry about 1e-5 of the field from 2 r0 outwards, but
    they grow toward r0 (an offset dipole at 0.94 r0: 2 % error at 1.2 r0, 34 % at 1.05 r0);
    close to the minimum sphere a larger N is needed."""

    frequency_hz: float
    r0_m: float
    n_max: int
    q: np.ndarray

    def __post_init__(self) -> None:
        q = np.asarray(self.q, dtype=complex).ravel()
        if q.size != mode_count(self.n_max):
            raise ValueError(f"{q.size} coefficients for N = {self.n_max}; need {mode_count(self.n_max)}")
        object.__setattr__(self, "q", q)

    @property
    def wavenumber_rad_per_m(self) -> float:
        return wavenumber_rad_per_m(self.frequency_hz)

    @property
    def radiated_power_w(self) -> float:
        """Total radiated power 0.5 * sum |Q|^2 (power normalization)."""
        return 0.5 * float(np.sum(np.abs(self.q) ** 2))

    def e_field(self, r_m, theta_rad, phi_rad) -> np.ndarray:
        """Complex E (V/m, peak) at the points, shape (..., 3): (E_r, E_theta, E_phi).

        Refuses points inside the minimum sphere: the expansion does not converge there.
        """
        r, theta, phi = np.broadcast_arrays(*(np.asarray(a, dtype=float) for a in (r_m, theta_rad, phi_rad)))
        if np.any(r.ravel() < self.r0_m * (1.0 - 1e-12)):
            raise FieldModelError(f"field asked at r = {float(r.min()):g} m, inside the minimum sphere "
                                  f"r0 = {self.r0_m:g} m, where the spherical-wave expansion does not converge")
        k = self.wavenumber_rad_per_m
        flat = [a.ravel() for a in (r, theta, phi)]
        out = np.empty((flat[0].size, 3), dtype=complex)
        for sl in _blocks(flat[0].size, self.n_max, 3):
            modes = mode_fields(self.n_max, k * flat[0][sl], flat[1][sl], flat[2][sl])
            out[sl] = np.einsum("j,jcp->pc", self.q, modes)
        return (k / math.sqrt(FREE_SPACE_ADMITTANCE_S)) * out.reshape(r.shape + (3,))

    def far_field(self, theta_rad, phi_rad) -> np.ndarray:
        """Far-field pattern ``sum Q_j K_j`` (sqrt(W)), shape (..., 2): (K_theta, K_phi).

        ``E -> k / sqrt(eta) * exp(ikr) / (kr) * far_field / sqrt(4 pi)``.
        """
        theta, phi = np.broadcast_arrays(np.asarray(theta_rad, dtype=float), np.asarray(phi_rad, dtype=float))
        flat_t, flat_p = theta.ravel(), phi.ravel()
        out = np.empty((flat_t.size, 2), dtype=complex)
        for sl in _blocks(flat_t.size, self.n_max, 2):
            out[sl] = np.einsum("j,jcp->pc", self.q, mode_patterns(self.n_max, flat_t[sl], flat_p[sl]))
        return out.reshape(theta.shape + (2,))

    def directivity(self, theta_rad, phi_rad) -> np.ndarray:
        """Directivity (linear) in the directions: |sum Q K|^2 / sum |Q|^2."""
        k = self.far_field(theta_rad, phi_rad)
        return np.sum(np.abs(k) ** 2, axis=-1) / (2.0 * self.radiated_power_w)


def hertzian_dipole_coefficients(moment_c_m, frequency_hz: float) -> SphericalWaveCoefficients:
    """Closed-form Q of an infinitesimal electric dipole ``p`` (C m, complex x/y/z) at the origin.

    Only the three TM modes of degree 1 radiate. Matching the dipole's far field
    ``k^2 / (4 pi eps0) exp(ikr) / r (p - r^(r^.p))`` to the expansion's gives, with
    ``A = sqrt(eta) k^2 / (4 pi eps0)``:
    ``Q_{2,0,1} = -A pz / c0`` with ``c0 = i sqrt(3/2) / (2 sqrt(pi))`` and ``Q_{2,+-1,1} = A (+-px - i py) / (2 c1)`` with
    ``c1 = i sqrt(3) / (4 sqrt(pi))``.
    """
    px, py, pz = (complex(v) for v in np.asarray(moment_c_m, dtype=complex).ravel())
    k = wavenumber_rad_per_m(frequency_hz)
    a = math.sqrt(FREE_SPACE_ADMITTANCE_S) * k**2 / (4.0 * math.pi * EPSILON_0_F_PER_M)
    c0 = 1j * math.sqrt(1.5) / (2.0 * math.sqrt(math.pi))
    c1 = 1j * math.sqrt(3.0) / (4.0 * math.sqrt(math.pi))
    q = np.zeros(mode_count(1), dtype=complex)
    q[mode_index(2, 0, 1) - 1] = -a * pz / c0
    q[mode_index(2, 1, 1) - 1] = a * (px - 1j * py) / (2.0 * c1)
    q[mode_index(2, -1, 1) - 1] = -a * (px + 1j * py) / (2.0 * c1)
    return SphericalWaveCoefficients(frequency_hz=frequency_hz, r0_m=0.0, n_max=1, q=q)


def write_coefficients(path: str | Path, coefficients: SphericalWaveCoefficients) -> Path:
    """Store the coefficients as .npz (frequency_hz, r0_m, n_max, convention, q), atomically."""
    buffer = io.BytesIO()
    np.savez(buffer, frequency_hz=coefficients.frequency_hz, r0_m=coefficients.r0_m,
             n_max=coefficients.n_max, convention=CONVENTION, q=coefficients.q)
    return write_bytes_atomic(path, buffer.getvalue())


def read_coefficients(path: str | Path) -> SphericalWaveCoefficients:
    """Read a file written by :func:`write_coefficients`; a bad file is a one-line ScenarioError."""
    path = Path(path)
    try:
        with np.load(path, allow_pickle=False) as data:
            fields = {name: data[name] for name in data.files}
    except FileNotFoundError:
        raise ScenarioError(str(path), "file", "no such file") from None
    except (OSError, ValueError, zipfile.BadZipFile) as exc:
        raise ScenarioError(str(path), "file", f"not a spherical-wave coefficient file (.npz): "
                                               f"{str(exc).splitlines()[0] if str(exc) else type(exc).__name__}") from None
    for name in ("frequency_hz", "r0_m", "n_max", "convention", "q"):
        if name not in fields:
            raise ScenarioError(str(path), name, "missing")
    if str(fields["convention"]) != CONVENTION:
        raise ScenarioError(str(path), "convention", f"{str(fields['convention'])!r}; this reader knows {CONVENTION!r}")
    return _coefficients_from_fields(path, fields)


def _coefficients_from_fields(path: Path, fields: dict) -> SphericalWaveCoefficients:
    frequency_hz, r0_m = float(fields["frequency_hz"]), float(fields["r0_m"])
    n_max = int(fields["n_max"])
    if not (math.isfinite(frequency_hz) and frequency_hz > 0):
        raise ScenarioError(str(path), "frequency_hz", f"must be a positive number, got {frequency_hz:g}")
    if not (math.isfinite(r0_m) and r0_m >= 0):
        raise ScenarioError(str(path), "r0_m", f"must be >= 0, got {r0_m:g}")
    if n_max < 1:
        raise ScenarioError(str(path), "n_max", f"must be >= 1, got {n_max}")
    q = np.asarray(fields["q"])
    if q.ndim != 1 or q.size != mode_count(n_max) or not np.iscomplexobj(q):
        raise ScenarioError(str(path), "q", f"need {mode_count(n_max)} complex coefficients for n_max = {n_max}, "
                                            f"got {q.size} of {q.dtype}")
    if not np.all(np.isfinite(q)):
        raise ScenarioError(str(path), "q", "not all finite")
    return SphericalWaveCoefficients(frequency_hz=frequency_hz, r0_m=r0_m, n_max=n_max, q=q)
