"""Principal-plane cuts of a sampled pattern, its -3 dB beamwidth and its peak direction.

Pure numpy on flat arrays of samples (phi_deg, theta_deg, power_db) of one sphere, so that a
measured shell, a reference or a synthetic pattern go through the same code. A cut through the
half-planes ``phi`` and ``phi + 180`` is read as one line over a signed angle: ``+theta`` on the
``phi`` side, ``-theta`` on the other, so ``-theta_max..theta_max`` (the E-plane is phi = 0/180,
the H-plane phi = 90/270 for a DUT polarized along x). A ring that does not sample the cut's phi
gives it by linear interpolation in dB between its neighbours along phi (a 20 deg phi step has
no 90 deg sample); the cut says when it did.

Angles and the beamwidth are in degrees; powers in dB (any reference: dBm, or normalized).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np

#: Two sampled angles closer than this are the same angle.
ANGLE_TOL_DEG = 1e-6
#: Half-power level below the cut's maximum.
HALF_POWER_DB = 3.0
#: A ring interpolates the cut's phi only from neighbours at most this many of its smallest
#: phi steps apart (one missing sample may be bridged, a half-empty ring may not).
MAX_GAP_STEPS = 2.0
E_PLANE_PHI_DEG = 0.0
H_PLANE_PHI_DEG = 90.0


@dataclass(frozen=True, eq=False)
class Cut:
    """One principal-plane cut: power over the signed angle, ascending."""

    phi_deg: float  # the half-plane at positive angles; negative angles are at phi + 180
    angle_deg: np.ndarray
    power_db: np.ndarray
    interpolated: bool  # some values come from interpolation along phi

    def __len__(self) -> int:
        return len(self.angle_deg)


@dataclass(frozen=True)
class BeamSummary:
    """Peak direction and principal-plane beamwidths of one sampled pattern (None: undefined,
    e.g. the beam does not fall 3 dB inside the sampled span)."""

    peak_phi_deg: float | None  # the largest sample
    peak_theta_deg: float | None
    peak_db: float | None
    refined_peak_phi_deg: float | None  # between the grid lines (refined_peak_direction)
    refined_peak_theta_deg: float | None
    e_peak_deg: float | None
    e_beamwidth_deg: float | None
    h_peak_deg: float | None
    h_beamwidth_deg: float | None


def _as_arrays(phi_deg, theta_deg, power_db) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    phi = np.mod(np.asarray(phi_deg, dtype=float), 360.0)
    theta = np.asarray(theta_deg, dtype=float)
    power = np.asarray(power_db, dtype=float)
    if not phi.shape == theta.shape == power.shape or phi.ndim != 1:
        raise ValueError("phi_deg, theta_deg and power_db must be 1-D arrays of one length")
    keep = np.isfinite(phi) & np.isfinite(theta) & np.isfinite(power)
    return phi[keep], theta[keep], power[keep]


def _phi_distance(a: np.ndarray | float, b: float) -> np.ndarray:
    return np.abs((np.asarray(a) - b + 180.0) % 360.0 - 180.0)


def ring_value_at(phi_deg: np.ndarray, power_db: np.ndarray, phi_cut_deg: float
                  ) -> tuple[float, bool] | None:
    """The power of one theta ring at ``phi_cut_deg``: (value, interpolated), or None when the
    ring has no sample there and no close enough neighbours on both sides."""
    phi = np.mod(np.asarray(phi_deg, dtype=float), 360.0)
    power = np.asarray(power_db, dtype=float)
    exact = _phi_distance(phi, phi_cut_deg) < ANGLE_TOL_DEG
    if exact.any():
        return float(np.mean(power[exact])), False
    if len(phi) < 2:
        return None
    order = np.argsort(phi)
    phi, power = phi[order], power[order]
    steps = np.diff(np.append(phi, phi[0] + 360.0))
    step = float(steps[steps > ANGLE_TOL_DEG].min())
    offset = (phi - phi_cut_deg) % 360.0  # how far past the cut each sample lies
    above = int(np.argmin(offset))
    below = int(np.argmax(offset))
    gap = offset[above] + (360.0 - offset[below])
    if gap > MAX_GAP_STEPS * step + ANGLE_TOL_DEG:
        return None
    w = (360.0 - offset[below]) / gap
    return float(power[below] + w * (power[above] - power[below])), True


def principal_cut(phi_deg, theta_deg, power_db, phi_cut_deg: float) -> Cut:
    """The cut through ``phi_cut_deg`` and ``phi_cut_deg + 180`` of a sampled sphere.

    Each theta ring contributes its value at both half-planes; the pole (theta = 0) is one
    direction whatever phi, so its two values are averaged into angle 0."""
    phi, theta, power = _as_arrays(phi_deg, theta_deg, power_db)
    angles: list[float] = []
    values: list[float] = []
    interpolated = False
    for ring_theta in np.unique(theta):
        on_ring = np.abs(theta - ring_theta) < ANGLE_TOL_DEG
        sides = []
        for sign, side_phi in ((1.0, phi_cut_deg), (-1.0, phi_cut_deg + 180.0)):
            got = ring_value_at(phi[on_ring], power[on_ring], side_phi % 360.0)
            if got is not None:
                sides.append((sign, got[0]))
                interpolated |= got[1]
        if not sides:
            continue
        if abs(ring_theta) < ANGLE_TOL_DEG:
            angles.append(0.0)
            values.append(float(np.mean([v for _, v in sides])))
        else:
            angles += [sign * float(ring_theta) for sign, _ in sides]
            values += [v for _, v in sides]
    order = np.argsort(angles)
    return Cut(float(phi_cut_deg) % 360.0, np.asarray(angles, dtype=float)[order],
               np.asarray(values, dtype=float)[order], interpolated)


def _crossing(a0: float, p0: float, a1: float, p1: float, level: float) -> float:
    """The angle between two samples where the line through them (in dB) meets ``level``."""
    return float(a0 + (level - p0) / (p1 - p0) * (a1 - a0))


def beam_edges_deg(angle_deg, power_db, level_db: float = HALF_POWER_DB
                   ) -> tuple[float | None, float | None]:
    """The angles, either side of the cut's maximum, where the power first falls ``level_db``
    below that maximum (linear interpolation in dB between samples); None on a side where it
    does not fall that far within the samples."""
    angle = np.asarray(angle_deg, dtype=float)
    power = np.asarray(power_db, dtype=float)
    if len(angle) == 0:
        return None, None
    i_max = int(np.argmax(power))
    level = float(power[i_max]) - level_db
    left = right = None
    for j in range(i_max + 1, len(angle)):
        if power[j] < level:
            right = _crossing(angle[j - 1], power[j - 1], angle[j], power[j], level)
            break
    for j in range(i_max - 1, -1, -1):
        if power[j] < level:
            left = _crossing(angle[j + 1], power[j + 1], angle[j], power[j], level)
            break
    return left, right


def beamwidth_deg(angle_deg, power_db, level_db: float = HALF_POWER_DB) -> float | None:
    """Full width of the main beam ``level_db`` (default 3 dB) below the cut's maximum; None
    when the beam does not fall that far on both sides within the samples."""
    left, right = beam_edges_deg(angle_deg, power_db, level_db)
    return None if left is None or right is None else right - left


def peak_angle_deg(angle_deg, power_db) -> float | None:
    """The cut's peak: the vertex of the parabola (in dB) through the largest sample and its two
    neighbours, kept between them; the sample itself at either end of the cut."""
    angle = np.asarray(angle_deg, dtype=float)
    power = np.asarray(power_db, dtype=float)
    if len(angle) == 0:
        return None
    i = int(np.argmax(power))
    if i == 0 or i == len(angle) - 1:
        return float(angle[i])
    return _vertex(angle[i - 1:i + 2], power[i - 1:i + 2])


def _vertex(angle, power) -> float:
    """The vertex of the parabola through three (angle, dB) points, the middle one the largest,
    kept between the outer two; the middle angle when they do not bend down."""
    (a0, a1, a2), (p0, p1, p2) = angle, power
    denom = (a0 - a1) * (a0 - a2) * (a1 - a2)
    curvature = (a2 * (p1 - p0) + a1 * (p0 - p2) + a0 * (p2 - p1)) / denom
    if curvature >= 0.0:  # flat top: no vertex to refine to
        return float(a1)
    slope = (a2 ** 2 * (p0 - p1) + a1 ** 2 * (p2 - p0) + a0 ** 2 * (p1 - p2)) / denom
    return float(np.clip(-slope / (2.0 * curvature), a0, a2)) + 0.0  # never "-0.0"


def peak_direction(phi_deg, theta_deg, power_db) -> tuple[float, float, float] | None:
    """(phi_deg, theta_deg, power_db) of the largest sample; None without samples. At the
    pole the phi of the sample is kept (theta = 0 is one direction whatever phi)."""
    phi, theta, power = _as_arrays(phi_deg, theta_deg, power_db)
    if len(power) == 0:
        return None
    i = int(np.argmax(power))
    return float(phi[i]), float(theta[i]), float(power[i])


def refined_peak_direction(phi_deg, theta_deg, power_db) -> tuple[float, float] | None:
    """(phi_deg, theta_deg) of the beam's peak between the grid lines: the largest sample moved
    to the vertex of the parabola (in dB) through it and its neighbours along its meridian
    (theta, across the pole) and, separately, along its ring (phi). Exact for a beam parabolic
    in dB along both; None without samples."""
    peak = peak_direction(phi_deg, theta_deg, power_db)
    if peak is None:
        return None
    phi0, theta0, _ = peak
    phi, theta, power = _as_arrays(phi_deg, theta_deg, power_db)
    meridian = principal_cut(phi, theta, power, phi0)
    signed = peak_angle_deg(meridian.angle_deg, meridian.power_db)
    if signed is None or abs(signed) < ANGLE_TOL_DEG:
        return phi0, 0.0
    if signed < 0.0:  # across the pole: the other half of the meridian
        return (phi0 + 180.0) % 360.0, -signed
    return _ring_vertex_deg(phi[np.abs(theta - theta0) < ANGLE_TOL_DEG],
                            power[np.abs(theta - theta0) < ANGLE_TOL_DEG], phi0), signed


def _ring_vertex_deg(phi: np.ndarray, power: np.ndarray, phi0: float) -> float:
    """The parabola vertex along one ring through the sample at ``phi0`` and its neighbours."""
    offset = (phi - phi0 + 180.0) % 360.0 - 180.0  # signed, the peak at 0
    before, after = offset < -ANGLE_TOL_DEG, offset > ANGLE_TOL_DEG
    if not before.any() or not after.any():
        return phi0
    i, j = np.argmax(np.where(before, offset, -np.inf)), np.argmin(np.where(after, offset, np.inf))
    at = np.abs(offset) <= ANGLE_TOL_DEG
    vertex = _vertex((offset[i], 0.0, offset[j]), (power[i], float(np.max(power[at])), power[j]))
    out = (phi0 + vertex) % 360.0
    return out if out < 360.0 - ANGLE_TOL_DEG else 0.0  # a hair below 0 is 0, not 360


def direction_error_deg(phi_a_deg: float, theta_a_deg: float, phi_b_deg: float,
                        theta_b_deg: float) -> float:
    """Great-circle angle between two directions (deg)."""
    def unit(phi: float, theta: float) -> np.ndarray:
        p, t = math.radians(phi), math.radians(theta)
        return np.array([math.sin(t) * math.cos(p), math.sin(t) * math.sin(p), math.cos(t)])

    cos = float(np.clip(unit(phi_a_deg, theta_a_deg) @ unit(phi_b_deg, theta_b_deg), -1.0, 1.0))
    return math.degrees(math.acos(cos))


def beam_summary(phi_deg, theta_deg, power_db, h_plane=None) -> BeamSummary:
    """Peak direction and E-/H-plane peak angle and -3 dB beamwidth of a sampled sphere.

    ``h_plane``: other (phi_deg, theta_deg, power_db) samples to cut the H-plane from, e.g. the
    e_phi readings of a dual-polarization scan (for a DUT polarized along phi = 0 its field
    lies along e_theta in the E-plane and along e_phi in the H-plane)."""
    peak = peak_direction(phi_deg, theta_deg, power_db)
    e = principal_cut(phi_deg, theta_deg, power_db, E_PLANE_PHI_DEG)
    h = principal_cut(*(h_plane if h_plane is not None else (phi_deg, theta_deg, power_db)),
                      H_PLANE_PHI_DEG)
    refined = refined_peak_direction(phi_deg, theta_deg, power_db)
    return BeamSummary(
        peak_phi_deg=peak[0] if peak else None, peak_theta_deg=peak[1] if peak else None,
        peak_db=peak[2] if peak else None,
        refined_peak_phi_deg=refined[0] if refined else None,
        refined_peak_theta_deg=refined[1] if refined else None,
        e_peak_deg=peak_angle_deg(e.angle_deg, e.power_db),
        e_beamwidth_deg=beamwidth_deg(e.angle_deg, e.power_db),
        h_peak_deg=peak_angle_deg(h.angle_deg, h.power_db),
        h_beamwidth_deg=beamwidth_deg(h.angle_deg, h.power_db))


#: (phi_deg, theta_deg, power_db) samples of one sphere.
Samples = Sequence[tuple[float, float, float]]


@dataclass(frozen=True)
class ShellSamples:
    """One sphere's measured and reference samples; ``measured_h`` / ``reference_h``: other
    readings for the H-plane cut (empty: the H-plane is cut from the same samples)."""

    measured: Samples
    reference: Samples
    measured_h: Samples = ()
    reference_h: Samples = ()


@dataclass(frozen=True)
class BeamComparison:
    """One sphere's beam, measured against the reference (None: no reference there).
    ``h_plane_reading``: the probe polarization the H-plane was cut from (None: no co-polar
    reading there, so no H-plane peak or width)."""

    radius_m: float
    measured: BeamSummary
    reference: BeamSummary | None
    h_plane_reading: str | None = None

    @property
    def peak_error_deg(self) -> float | None:
        """Angle between the measured and the reference (refined) peak direction."""
        m, r = self.measured, self.reference
        if r is None or None in (m.refined_peak_phi_deg, m.refined_peak_theta_deg,
                                 r.refined_peak_phi_deg, r.refined_peak_theta_deg):
            return None
        return direction_error_deg(m.refined_peak_phi_deg, m.refined_peak_theta_deg,
                                   r.refined_peak_phi_deg, r.refined_peak_theta_deg)

    def _difference(self, name: str) -> float | None:
        m = getattr(self.measured, name)
        r = None if self.reference is None else getattr(self.reference, name)
        return None if m is None or r is None else m - r

    @property
    def e_beamwidth_error_deg(self) -> float | None:
        return self._difference("e_beamwidth_deg")

    @property
    def h_beamwidth_error_deg(self) -> float | None:
        return self._difference("h_beamwidth_deg")

    def to_json_dict(self) -> dict:
        return {"radius_m": self.radius_m, "measured": dataclasses.asdict(self.measured),
                "reference": None if self.reference is None
                else dataclasses.asdict(self.reference),
                "peak_error_deg": self.peak_error_deg,
                "e_beamwidth_error_deg": self.e_beamwidth_error_deg,
                "h_beamwidth_error_deg": self.h_beamwidth_error_deg,
                "h_plane_reading": self.h_plane_reading}


def compare_beams(samples: Mapping[float, ShellSamples], h_plane_reading: str
                  ) -> tuple[BeamComparison, ...]:
    """The beam comparison of each sphere (radii ascending; no reference samples: None).

    The H-plane is read only from a shell's own H-plane readings (``h_plane_reading``, e.g. a
    dual-polarization scan's e_phi ones): the readings that give the E-plane are, at phi = 90
    deg, the cross-polar component of a DUT polarized along phi = 0, some 30 dB down, and a
    width read from them would be a number measured on the wrong thing."""
    out = []
    for radius in sorted(samples):
        shell = samples[radius]
        m = _without_h(beam_summary(*_columns(shell.measured)))
        r = (_without_h(beam_summary(*_columns(shell.reference))) if len(shell.reference)
             else None)
        if shell.measured_h:
            m = _with_h(m, shell.measured_h)
            # The reference's H-plane is that of its own readings there (none: undefined).
            r = None if r is None else (_with_h(r, shell.reference_h) if shell.reference_h
                                        else r)
        out.append(BeamComparison(float(radius), m, r,
                                  h_plane_reading if shell.measured_h else None))
    return tuple(out)


def _without_h(summary: BeamSummary) -> BeamSummary:
    return dataclasses.replace(summary, h_peak_deg=None, h_beamwidth_deg=None)


def _with_h(summary: BeamSummary, h_samples: Samples) -> BeamSummary:
    h = principal_cut(*_columns(h_samples), H_PLANE_PHI_DEG)
    return dataclasses.replace(summary, h_peak_deg=peak_angle_deg(h.angle_deg, h.power_db),
                               h_beamwidth_deg=beamwidth_deg(h.angle_deg, h.power_db))


def _columns(triples: Samples) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    a = np.asarray(triples, dtype=float).reshape(-1, 3)
    return a[:, 0], a[:, 1], a[:, 2]
