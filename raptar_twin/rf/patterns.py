"""Antenna gain patterns: interpolated tables and the two built-in analytic patterns.

Convention for every pattern (tables, imports, built-ins): gain in dBi over the antenna's own
frame, theta from +z (boresight / broadside), phi from +x (the E-field direction) toward +y, so
phi = 0 is the E-plane and phi = 90 deg the H-plane. Polarization is handled by the link budget
from the 3-D E-field direction (the x axis projected onto the wavefront), not by the pattern.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass
from typing import Protocol, runtime_checkable

import numpy as np
from scipy.interpolate import RegularGridInterpolator

from raptar_twin.errors import PatternError
from raptar_twin.rf.config import SPEED_OF_LIGHT_M_PER_S, RfConfig

# Aperture theory has no back radiation; real horns radiate ~40-50 dB below the peak behind.
HORN_PATTERN_FLOOR_DB = -45.0
# Two samples of one (theta, phi) direction in a table may differ by this much (export rounding).
DUPLICATE_TOLERANCE_DB = 0.01
# A direction this close outside a table's sampled edge is on it: exports round angles to
# 1e-3 deg, and point keys match coordinates to the same precision.
SAMPLED_EDGE_TOLERANCE_DEG = 1e-3


@runtime_checkable
class AntennaPattern(Protocol):
    name: str

    def gain_dbi(self, theta_rad, phi_rad) -> np.ndarray:
        """Gain (dBi) in direction(s) (theta, phi) of the antenna frame; broadcasts."""
        ...


def direction_angles(u: np.ndarray) -> tuple[float, float]:
    """(theta_rad, phi_rad) of a unit vector in an antenna frame; phi in [0, 2 pi)."""
    theta = math.acos(max(-1.0, min(1.0, float(u[2]))))
    phi = math.atan2(float(u[1]), float(u[0])) % (2 * math.pi)
    return theta, phi


def _normalize_angles(theta_deg: np.ndarray, phi_deg: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Fold any (theta, phi) onto theta in [0, 180], phi in [0, 360) (the same direction)."""
    t = np.mod(np.asarray(theta_deg, dtype=float), 360.0)
    p = np.asarray(phi_deg, dtype=float).copy()
    back = t > 180.0
    t[back] = 360.0 - t[back]
    p[back] += 180.0
    p = np.round(np.mod(p, 360.0), 9) % 360.0  # rounding keeps 359.9999999999 from being a new node
    return np.round(t, 9), p


@dataclass(frozen=True, eq=False)
class TablePattern:
    """Gain on a regular (theta, phi) grid, bilinear in dB (exact at nodes), periodic in phi.

    ``gain_dbi[i, j]`` is the gain at ``theta_deg[i]``, ``phi_deg[j]``. Outside the table's theta
    range (e.g. a measured hemisphere) the gain is the table's minimum: a conservative back lobe.
    A single phi column means a rotationally symmetric pattern.
    """

    theta_deg: np.ndarray
    phi_deg: np.ndarray
    gain_dbi_grid: np.ndarray
    name: str = "table"

    def __post_init__(self) -> None:
        t = np.asarray(self.theta_deg, dtype=float)
        p = np.asarray(self.phi_deg, dtype=float)
        g = np.asarray(self.gain_dbi_grid, dtype=float)
        if t.ndim != 1 or p.ndim != 1 or g.shape != (t.size, p.size):
            raise PatternError(f"gain grid shape {g.shape} != (len(theta), len(phi)) = ({t.size}, {p.size})")
        if t.size < 2:
            raise PatternError("a pattern table needs at least two theta values")
        if np.any(np.diff(t) <= 0) or np.any(np.diff(p) <= 0):
            raise PatternError("theta and phi values must be strictly increasing")
        if t[0] < 0 or t[-1] > 180 or p[0] < 0 or p[-1] >= 360:
            raise PatternError("theta must lie in [0, 180] deg and phi in [0, 360) deg")
        if not np.all(np.isfinite(g)):
            raise PatternError("gain values must be finite")
        for name, arr in (("theta_deg", t), ("phi_deg", p), ("gain_dbi_grid", g)):
            arr.setflags(write=False)
            object.__setattr__(self, name, arr)
        object.__setattr__(self, "_floor_dbi", float(g.min()))
        if p.size > 1:
            ext_p = np.append(p, p[0] + 360.0)
            ext_g = np.concatenate([g, g[:, :1]], axis=1)
            interp = RegularGridInterpolator((t, ext_p), ext_g, method="linear",
                                             bounds_error=False, fill_value=None)
            object.__setattr__(self, "_interp", interp)

    @classmethod
    def from_samples(cls, theta_deg, phi_deg, gain_dbi, name: str = "table") -> TablePattern:
        """Build from scattered samples of a full regular grid (any order, any angle convention)."""
        t, p = _normalize_angles(np.ravel(theta_deg), np.ravel(phi_deg))
        g = np.asarray(gain_dbi, dtype=float).ravel()
        if not (t.size == p.size == g.size) or t.size == 0:
            raise PatternError("theta, phi and gain need the same, non-zero number of samples")
        # At the poles every phi is the same direction; keep them as separate grid nodes.
        ut, up = np.unique(t), np.unique(p)
        grid = np.full((ut.size, up.size), np.nan)
        it, ip = np.searchsorted(ut, t), np.searchsorted(up, p)
        for i, j, v in zip(it, ip, g):
            old = grid[i, j]
            if np.isnan(old):
                grid[i, j] = v
            elif abs(old - v) > DUPLICATE_TOLERANCE_DB:
                raise PatternError(f"conflicting gains {old:g} and {v:g} dBi at theta={ut[i]:g}, phi={up[j]:g} deg")
        # A pole is one direction: exports that list it at only some phi (CST's theta -180..180
        # layout) are completed with the mean of the pole samples present.
        for i in (0, ut.size - 1):
            if ut[i] in (0.0, 180.0) and np.any(np.isnan(grid[i])) and not np.all(np.isnan(grid[i])):
                grid[i] = np.where(np.isnan(grid[i]), np.nanmean(grid[i]), grid[i])
        missing = int(np.isnan(grid).sum())
        if missing:
            i, j = np.argwhere(np.isnan(grid))[0]
            raise PatternError(f"not a regular (theta, phi) grid: {missing} of {grid.size} combinations "
                               f"missing, e.g. theta={ut[i]:g}, phi={up[j]:g} deg")
        return cls(ut, up, grid, name)

    def samples(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Flattened (theta_deg, phi_deg, gain_dbi), phi-major (theta runs fastest), like CST."""
        P, T = np.meshgrid(self.phi_deg, self.theta_deg)
        return T.T.ravel(), P.T.ravel(), self.gain_dbi_grid.T.ravel()

    def gain_dbi(self, theta_rad, phi_rad) -> np.ndarray:
        t = np.degrees(np.asarray(theta_rad, dtype=float))
        p = np.mod(np.degrees(np.asarray(phi_rad, dtype=float)), 360.0)
        t, p = np.broadcast_arrays(t, p)
        if self.phi_deg.size == 1:
            out = np.interp(t, self.theta_deg, self.gain_dbi_grid[:, 0])
        else:
            # Map phi into [phi0, phi0 + 360] so the periodic extension covers every query.
            p = self.phi_deg[0] + np.mod(p - self.phi_deg[0], 360.0)
            out = self._interp(np.stack([t, p], axis=-1).reshape(-1, 2)).reshape(t.shape)
        outside = (t < self.theta_deg[0]) | (t > self.theta_deg[-1])
        return np.where(outside, self._floor_dbi, out)

    @property
    def full_phi(self) -> bool:
        """Whether the phi samples go round the circle: one column (rotationally symmetric),
        or no gap across 360 deg wider than the widest step between samples."""
        p = self.phi_deg
        if p.size == 1:
            return True
        return p[0] + 360.0 - p[-1] <= float(np.max(np.diff(p))) + SAMPLED_EDGE_TOLERANCE_DEG

    def sampled(self, theta_rad, phi_rad) -> np.ndarray:
        """Whether each direction lies in the region the table samples (theta between its first
        and last theta, phi between its first and last phi unless :attr:`full_phi`; at a
        sampled pole every phi). Outside it :meth:`gain_dbi` does not interpolate but makes a
        value up (the floor, or a bridge across the phi gap): no reference there."""
        tol = SAMPLED_EDGE_TOLERANCE_DEG
        t = np.degrees(np.asarray(theta_rad, dtype=float))
        p = np.mod(np.degrees(np.asarray(phi_rad, dtype=float)), 360.0)
        t, p = np.broadcast_arrays(t, p)
        t0, t1 = float(self.theta_deg[0]), float(self.theta_deg[-1])
        inside = (t >= t0 - tol) & (t <= t1 + tol)
        if self.full_phi:
            return inside
        p0, span = float(self.phi_deg[0]), float(self.phi_deg[-1] - self.phi_deg[0])
        in_phi = np.mod(p - p0 + tol, 360.0) <= span + 2.0 * tol
        pole = ((t <= tol) & (t0 == 0.0)) | ((t >= 180.0 - tol) & (t1 == 180.0))
        return inside & (in_phi | pole)

    def sampled_region(self) -> str:
        """The sampled region in words, for messages: ``theta 0-10 deg, phi 0-355 deg``."""
        t, p = self.theta_deg, self.phi_deg
        phi = "every phi" if self.full_phi else f"phi {p[0]:g}-{p[-1]:g} deg"
        return f"theta {t[0]:g}-{t[-1]:g} deg, {phi}"


def sample_pattern(pattern: AntennaPattern, theta_step_deg: float = 1.0, phi_step_deg: float = 1.0,
                   name: str | None = None) -> TablePattern:
    """Tabulate any pattern on theta 0..180 (inclusive) x phi 0..360 (exclusive)."""
    t = np.linspace(0.0, 180.0, round(180.0 / theta_step_deg) + 1)
    p = np.arange(round(360.0 / phi_step_deg)) * phi_step_deg
    T, P = np.meshgrid(np.radians(t), np.radians(p), indexing="ij")
    return TablePattern(t, p, pattern.gain_dbi(T, P), name or pattern.name)


class DutPattern:
    """Built-in BGT60TR13C-like Tx patch: elliptical Gaussian beam (in dB) with a tilted axis.

    ``G = G0 - 12 (alpha / HPBW(psi))^2`` with alpha the angle from the beam axis and psi the
    azimuth around it from the E-plane; ``1/HPBW(psi)^2 = cos^2/HPBW_E^2 + sin^2/HPBW_H^2`` gives
    exactly -3 dB at half the beamwidth in both principal planes. Floored at G0 + backlobe.
    Assumptions (see RfConfig): 6 dBi, 70 deg E / 80 deg H, tilted 15 deg toward phi = 0.
    """

    def __init__(self, peak_gain_dbi: float, hpbw_e_deg: float, hpbw_h_deg: float,
                 tilt_deg: float = 0.0, tilt_phi_deg: float = 0.0, backlobe_db: float = -20.0,
                 name: str = "dut_builtin") -> None:
        self.name = name
        self.peak_gain_dbi = float(peak_gain_dbi)
        self._inv_e2 = 1.0 / hpbw_e_deg**2
        self._inv_h2 = 1.0 / hpbw_h_deg**2
        self._floor_dbi = self.peak_gain_dbi + backlobe_db
        t, p = math.radians(tilt_deg), math.radians(tilt_phi_deg)
        self._axis = np.array([math.sin(t) * math.cos(p), math.sin(t) * math.sin(p), math.cos(t)])
        # E-plane reference: the x axis (E-field) made perpendicular to the beam axis.
        x = np.array([1.0, 0.0, 0.0]) - self._axis[0] * self._axis
        self._e_ref = x / np.linalg.norm(x)
        self._h_ref = np.cross(self._axis, self._e_ref)

    @classmethod
    def from_config(cls, config: RfConfig) -> DutPattern:
        return cls(config.dut_peak_gain_dbi, config.dut_hpbw_e_deg, config.dut_hpbw_h_deg,
                   config.dut_beam_tilt_deg, config.dut_beam_tilt_phi_deg, config.dut_backlobe_db)

    def gain_dbi(self, theta_rad, phi_rad) -> np.ndarray:
        t, p = np.broadcast_arrays(np.asarray(theta_rad, float), np.asarray(phi_rad, float))
        u = np.stack([np.sin(t) * np.cos(p), np.sin(t) * np.sin(p), np.cos(t)], axis=-1)
        alpha_deg = np.degrees(np.arccos(np.clip(u @ self._axis, -1.0, 1.0)))
        ce, ch = u @ self._e_ref, u @ self._h_ref
        rho2 = ce**2 + ch**2
        with np.errstate(invalid="ignore", divide="ignore"):
            inv_bw2 = np.where(rho2 > 0, (ce**2 * self._inv_e2 + ch**2 * self._inv_h2) / rho2, self._inv_e2)
        return np.maximum(self.peak_gain_dbi - 12.0 * alpha_deg**2 * inv_bw2, self._floor_dbi)


def _horn_field(theta, phi, ka_e_half: float, ka_h_half: float) -> np.ndarray:
    """Normalized aperture field: uniform along E (x), cosine (TE10) along H (y), obliquity."""
    s = np.sin(theta)
    x = ka_e_half * s * np.cos(phi)
    y = ka_h_half * s * np.sin(phi)
    f_e = np.sinc(x / np.pi)  # numpy sinc is sin(pi x)/(pi x)
    d = 1.0 - (2.0 * y / np.pi) ** 2
    near = np.abs(d) < 1e-9
    f_h = np.where(near, np.pi / 4.0, np.cos(y) / np.where(near, 1.0, d))
    return f_e * f_h * (1.0 + np.cos(theta)) / 2.0


@functools.lru_cache(maxsize=16)
def _horn_directivity(ka_e_half: float, ka_h_half: float) -> float:
    """4 pi |F(0)|^2 / integral |F|^2 dOmega, over the quarter sphere the pattern's symmetry allows."""
    theta = np.linspace(0.0, np.pi, 6001)
    phi = np.linspace(0.0, np.pi / 2, 181)
    T, P = np.meshgrid(theta, phi, indexing="ij")
    f2 = _horn_field(T, P, ka_e_half, ka_h_half) ** 2
    inner = np.trapezoid(f2, phi, axis=1)
    total = 4.0 * np.trapezoid(inner * np.sin(theta), theta)
    return 4.0 * np.pi / total


class HornPattern:
    """Built-in pyramidal horn pattern from aperture theory (E x H aperture, phase-error free).

    E-plane: uniform illumination over ``aperture_e_m`` (along probe x); H-plane: the TE10 cosine
    over ``aperture_h_m`` (probe y); Huygens-source obliquity (1 + cos theta)/2. The directivity is
    the numerical integral of the pattern (taper efficiency 8/pi^2 -> ~27 dBi for 30 x 40 mm at
    60.5 GHz); the pattern is floored HORN_PATTERN_FLOOR_DB below the peak.
    """

    def __init__(self, aperture_e_m: float, aperture_h_m: float, freq_hz: float,
                 name: str = "horn_builtin") -> None:
        self.name = name
        k = 2.0 * np.pi * freq_hz / SPEED_OF_LIGHT_M_PER_S
        self._ka_e_half = float(k * aperture_e_m / 2.0)
        self._ka_h_half = float(k * aperture_h_m / 2.0)
        self.peak_gain_dbi = 10.0 * math.log10(_horn_directivity(self._ka_e_half, self._ka_h_half))

    @classmethod
    def from_config(cls, config: RfConfig) -> HornPattern:
        return cls(config.horn_aperture_e_m, config.horn_aperture_h_m, config.freq_hz)

    def gain_dbi(self, theta_rad, phi_rad) -> np.ndarray:
        f = _horn_field(np.asarray(theta_rad, float), np.asarray(phi_rad, float),
                        self._ka_e_half, self._ka_h_half)
        with np.errstate(divide="ignore"):
            rel_db = 10.0 * np.log10(f**2)
        return self.peak_gain_dbi + np.maximum(rel_db, HORN_PATTERN_FLOOR_DB)


def with_null(pattern: AntennaPattern, theta_deg: float, phi_deg: float, depth_db: float,
              width_deg: float, step_deg: float = 1.0) -> TablePattern:
    """``pattern`` with a Gaussian null of ``depth_db`` (1-sigma angular width ``width_deg``)
    toward (theta, phi), tabulated every ``step_deg``: a twin DUT with a narrow feature that a
    coarse grid can miss."""
    theta = np.arange(0.0, 180.0 + 1e-9, step_deg)
    phi = np.arange(0.0, 360.0 - 1e-9, step_deg)
    T, P = np.meshgrid(np.radians(theta), np.radians(phi), indexing="ij")
    t0, p0 = math.radians(theta_deg), math.radians(phi_deg)
    cos_angle = (np.sin(T) * np.sin(t0) * np.cos(P - p0) + np.cos(T) * math.cos(t0))
    angle_deg = np.degrees(np.arccos(np.clip(cos_angle, -1.0, 1.0)))
    gain = pattern.gain_dbi(T, P) - depth_db * np.exp(-0.5 * (angle_deg / width_deg) ** 2)
    return TablePattern(theta, phi, gain, f"{getattr(pattern, 'name', 'pattern')}+null")
