"""Near-field coupling of the horn probe: Kirchhoff aperture integration instead of Friis.

At 4-15 cm the WR-15 horn (30 x 40 mm aperture, far-field distance 2 D^2 / lambda ~ 1 m) is deep
in its radiating near field: the spherical wave from the DUT has several radians of phase
curvature across the aperture, added to the horn's own flare phase error, so the horn couples
far less than its far-field gain predicts and the coupling falls off more slowly than 1/r^2.

Model (reciprocity + Kirchhoff-Huygens over the aperture plane z = 0 of the probe frame): the
probe's TE10 aperture field ``E_a(x, y) = cos(pi y / a_h) exp(-j k (x^2 / 2 L_e + y^2 / 2 L_h))``
(uniform along E = x, cosine along H = y; ``L_e``, ``L_h`` the flare slant lengths, 0 = no phase
error) is weighted by the field the DUT radiates toward each aperture element (its amplitude
pattern in that element's direction, so the DUT pattern is averaged over the aperture, as it is
in the lab) and summed with the exact phase ``exp(-j k R_i)`` and obliquity ``(1 + cos chi_i)``:

    C = k / (4 pi) * sum_i w_i E_a,i a_i exp(-j k R_i) / R_i (1 + cos chi_i)
    P_rx / P_tx = (lambda / 4 pi)^2 * 4 pi |C|^2 / sum_i w_i |E_a,i|^2

For a distant source ``4 pi |C|^2 / sum w|E_a|^2 -> G_dut G_horn(theta, phi) / r^2`` with the
aperture-theory directivity ``4 pi / lambda^2 |int E_a|^2 / int |E_a|^2``, so this reduces to
Friis with the far-field pattern. Nodes are Gauss-Legendre in both aperture directions; the
defaults converge to < 0.05 dB over the scan volume (tests/unit/test_rf_near_field.py).

Limitation (stated, not hidden): scalar aperture integration; the DUT-side polarization is taken
from the central ray; the aperture is not re-radiating here (probe-DUT multiple reflections are
``rf.installation``'s business).
"""

from __future__ import annotations

import functools
import math
from collections.abc import Callable

import numpy as np

from raptar_twin.rf.config import SPEED_OF_LIGHT_M_PER_S, RfConfig

# Gauss-Legendre nodes along E (30 mm) and H (40 mm): phase curvature at 4 cm reaches ~10 rad
# over the half aperture; these counts keep the coupling within 0.05 dB of a 4x denser rule.
DEFAULT_NODES_E = 24
DEFAULT_NODES_H = 32


@functools.lru_cache(maxsize=8)
def _gauss_legendre(n: int) -> tuple[np.ndarray, np.ndarray]:
    x, w = np.polynomial.legendre.leggauss(n)
    return x, w


class ApertureProbe:
    """The horn as a sampled aperture in its own frame (origin at the aperture centre, +z boresight,
    +x E-field), for exact near-field coupling to point sources in front of it."""

    def __init__(self, aperture_e_m: float, aperture_h_m: float, freq_hz: float,
                 flare_e_m: float = 0.0, flare_h_m: float = 0.0,
                 nodes_e: int = DEFAULT_NODES_E, nodes_h: int = DEFAULT_NODES_H) -> None:
        if not (aperture_e_m > 0 and aperture_h_m > 0 and freq_hz > 0):
            raise ValueError("aperture sizes and frequency must be > 0")
        if flare_e_m < 0 or flare_h_m < 0:
            raise ValueError("flare slant lengths must be >= 0 (0 = no phase error)")
        self.k = 2.0 * math.pi * freq_hz / SPEED_OF_LIGHT_M_PER_S
        self.wavelength_m = 2.0 * math.pi / self.k
        ge, we = _gauss_legendre(nodes_e)
        gh, wh = _gauss_legendre(nodes_h)
        x = ge * aperture_e_m / 2.0
        y = gh * aperture_h_m / 2.0
        X, Y = np.meshgrid(x, y, indexing="ij")
        W = np.outer(we * aperture_e_m / 2.0, wh * aperture_h_m / 2.0)
        phase = np.zeros_like(X)
        if flare_e_m > 0:
            phase += X**2 / (2.0 * flare_e_m)
        if flare_h_m > 0:
            phase += Y**2 / (2.0 * flare_h_m)
        field = np.cos(math.pi * Y / aperture_h_m) * np.exp(-1j * self.k * phase)
        self.points_m = np.stack([X.ravel(), Y.ravel(), np.zeros(X.size)], axis=1)  # probe frame
        self.weighted_field = (W * field).ravel()
        self.power_norm = float(np.sum(W * np.abs(field) ** 2))
        # Far-field boresight directivity of this aperture (the horn's nominal gain).
        self.peak_gain_dbi = 10.0 * math.log10(
            4.0 * math.pi / self.wavelength_m**2 * abs(np.sum(self.weighted_field)) ** 2 / self.power_norm)

    @classmethod
    def from_config(cls, config: RfConfig) -> ApertureProbe:
        return cls(config.horn_aperture_e_m, config.horn_aperture_h_m, config.freq_hz,
                   config.horn_flare_e_m, config.horn_flare_h_m)

    def element_positions(self, T_world_probe: np.ndarray) -> np.ndarray:
        """World positions (n, 3) of the aperture nodes for a probe pose."""
        return T_world_probe[:3, 3] + self.points_m @ T_world_probe[:3, :3].T

    def coupling(self, T_world_probe: np.ndarray, source_m: np.ndarray,
                 amplitude: Callable[[np.ndarray], np.ndarray] | np.ndarray | float = 1.0) -> complex:
        """Complex coupling amplitude of a point source at ``source_m`` (world), normalized so that
        ``|coupling|^2 = P_rx / P_tx * (4 pi / lambda)^2`` (i.e. G_src G_probe / r^2 in the far field).

        ``amplitude``: the source's field amplitude (sqrt of linear gain) toward each aperture node,
        either an array (n,) or a function of the unit directions (n, 3, world frame) from the
        source to the nodes. Sources behind the aperture plane do not couple (returns 0).
        """
        R_p = T_world_probe[:3, :3]
        q = self.element_positions(T_world_probe)
        v = q - np.asarray(source_m, float)
        dist = np.linalg.norm(v, axis=1)
        u = v / dist[:, None]
        cos_chi = -(u @ R_p[:, 2])  # angle between the probe boresight and the node->source ray
        if np.all(cos_chi <= 0.0):
            return 0j
        a = amplitude(u) if callable(amplitude) else amplitude
        obliquity = np.maximum(1.0 + cos_chi, 0.0)
        total = np.sum(self.weighted_field * a * np.exp(-1j * self.k * dist) / dist * obliquity)
        return complex(total * self._scale)

    @property
    def _scale(self) -> float:
        return self.k / (4.0 * math.pi) * math.sqrt(4.0 * math.pi / self.power_norm)

    def coupling_many(self, T_world_probe: np.ndarray, sources_m: np.ndarray,
                      amplitudes: np.ndarray) -> np.ndarray:
        """:meth:`coupling` of m isotropic point sources at once: ``sources_m`` (m, 3) world,
        ``amplitudes`` (m,) complex; returns (m,) complex couplings (0 for sources behind)."""
        R_p = T_world_probe[:3, :3]
        q = self.element_positions(T_world_probe)
        v = q[None, :, :] - np.asarray(sources_m, float)[:, None, :]  # (m, n, 3)
        dist = np.linalg.norm(v, axis=2)
        cos_chi = -(v @ R_p[:, 2]) / dist
        obliquity = np.maximum(1.0 + cos_chi, 0.0)
        kernel = np.exp(-1j * self.k * dist) / dist * obliquity
        return (kernel @ self.weighted_field) * np.asarray(amplitudes) * self._scale
