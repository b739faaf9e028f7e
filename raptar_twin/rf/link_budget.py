"""RfModel: received power at the analyzer for a probe pose and a DUT pose.

Direct path (Friis, far field; with ``near_field_enabled`` the aperture integral of
``rf.near_field`` replaces ``G_probe / r`` and the probe gain reported is the effective one):
    P_rx = P_tx + G_dut(dir) + G_probe(dir) + 20 log10(lambda / (4 pi r))
           + 10 log10(c^2 + XPD (1 - c^2)) - L_mixer - L_cable
with ``c = e_dut . e_probe`` the cosine between the two antennas' 3-D E-field vectors for that
ray (each antenna's x axis projected onto the wavefront) and XPD the cross-pol floor. Reflected
paths (``multipath``) add complex field amplitudes with phase ``-k L``; co- and cross-polar parts
are summed separately and only |E|^2 is observed. Installation scatterers (``rf.installation``:
board-edge diffraction, probe-DUT multiple reflection) add further complex terms the same way;
they are not part of the direct path, so the free-space reference never contains them.

Frames (project conventions): DUT +z broadside, +x its E-field; probe +z boresight (toward the
DUT), +x its E-field. Poses are 4x4 homogeneous transforms in the world (robot base) frame.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import NamedTuple, Protocol

import numpy as np

from raptar_twin.rf.config import RfConfig
from raptar_twin.rf.multipath import PlaneReflector, image_path
from raptar_twin.rf.near_field import ApertureProbe
from raptar_twin.rf.noise import dbm_to_mw, noise_floor_dbm, single_reading_dbm
from raptar_twin.rf.patterns import AntennaPattern, direction_angles

# Noise bandwidth of a single reading from ``received_power_dbm`` (the analyzer's default RBW).
DEFAULT_RBW_HZ = 1e6
_X = np.array([1.0, 0.0, 0.0])


def polarization_vector(u_local: np.ndarray) -> np.ndarray:
    """Unit E-field direction of an x-polarized antenna radiating toward ``u_local`` (own frame).

    The x axis projected onto the plane perpendicular to the ray (an x-directed current element's
    far field). Along +-x itself that projection vanishes; the gain there is low for any
    x-polarized antenna, and z is projected instead to keep the vector defined.
    """
    e = _X - u_local[0] * u_local
    n = np.linalg.norm(e)
    if n < 1e-9:
        e = np.array([0.0, 0.0, 1.0]) - u_local[2] * u_local
        n = np.linalg.norm(e)
    return e / n


@dataclass(frozen=True)
class PathContribution:
    name: str  # "direct" or the reflector's name
    length_m: float
    reflection_coefficient: float  # 1.0 for the direct path
    dut_gain_dbi: float
    probe_gain_dbi: float
    copol_cosine: float  # e_probe . (mirrored) e_dut, signed
    amplitude_db: float  # 20 log10 |field| of this path relative to the direct path


@dataclass(frozen=True)
class LinkBudget:
    """Noise-free breakdown; the direct-path terms add up to ``direct_power_dbm`` exactly."""

    tx_power_dbm: float
    distance_m: float
    dut_theta_deg: float
    dut_phi_deg: float
    probe_theta_deg: float
    probe_phi_deg: float
    dut_gain_dbi: float
    probe_gain_dbi: float
    free_space_db: float  # 20 log10(lambda / (4 pi r))
    polarization_db: float  # <= 0
    mixer_conversion_loss_db: float
    cable_loss_db: float
    direct_power_dbm: float
    multipath_db: float  # (total - chain error) - direct: multipath and installation scatterers
    total_power_dbm: float
    paths: tuple[PathContribution, ...]
    chain_error_db: float = 0.0  # as-built chain level error (RfConfig.chain_level_error_db)


class _DirectPath(NamedTuple):
    """The direct path of one probe/DUT pose pair (what ``link_budget`` builds the rest on)."""

    R_probe: np.ndarray
    p_probe_m: np.ndarray
    R_dut: np.ndarray
    p_dut_m: np.ndarray
    range_m: float
    angles_rad: tuple  # (theta_dut, phi_dut, theta_probe, phi_probe)
    gain_dut_dbi: float
    gain_probe_dbi: float
    copol_cos: float  # co-polar cosine of the two polarization vectors
    coupling: complex  # the direct path's complex coupling (``_coupling``)
    free_space_db: float
    polarization_db: float
    power_dbm: float


class SecondarySource(Protocol):
    """A scatterer near the DUT that re-radiates part of the DUT's field (``rf.installation``).

    ``contribution`` returns (complex amplitude on the same scale as the direct path's, co-pol
    cosine with the probe, path length m), or None where it does not reach the probe."""

    name: str

    def contribution(self, model: RfModel, T_world_probe: np.ndarray,
                     T_world_dut: np.ndarray) -> tuple[complex, float, float] | None: ...


def _split(T: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    T = np.asarray(T, dtype=float)
    if T.shape != (4, 4):
        raise ValueError(f"pose must be a 4x4 homogeneous transform, got shape {T.shape}")
    return T[:3, :3], T[:3, 3]


class RfModel:
    """Synthetic RF link between the DUT transmitter and the probe horn (see module docstring)."""

    def __init__(self, config: RfConfig, dut_pattern: AntennaPattern, probe_pattern: AntennaPattern,
                 reflectors: Sequence[PlaneReflector] = (), *, aperture: ApertureProbe | None = None,
                 secondary_sources: Sequence[SecondarySource] = ()) -> None:
        self.config = config
        self.dut_pattern = dut_pattern
        self.probe_pattern = probe_pattern
        self.reflectors = tuple(reflectors)
        # Near-field probe (None: Friis with ``probe_pattern``) and installation scatterers.
        self.aperture = aperture
        self.secondary_sources = tuple(secondary_sources)
        self._k = 2.0 * math.pi / config.wavelength_m
        self._xpd = 10.0 ** (config.cross_pol_floor_db / 10.0)

    def _ray(self, R_dut, R_probe, dep_world, arr_world, mirror=None):
        """Gains and co-pol cosine for a ray leaving the DUT along dep and arriving along arr."""
        u_dut = R_dut.T @ dep_world
        th_d, ph_d = direction_angles(u_dut)
        u_probe = R_probe.T @ (-arr_world)  # direction from the probe back toward the source
        th_p, ph_p = direction_angles(u_probe)
        g_d = float(self.dut_pattern.gain_dbi(th_d, ph_d))
        g_p = float(self.probe_pattern.gain_dbi(th_p, ph_p))
        e_dut = R_dut @ polarization_vector(u_dut)
        if mirror is not None:
            e_dut = mirror @ e_dut
        e_probe = R_probe @ polarization_vector(u_probe)
        c = float(np.clip(e_dut @ e_probe, -1.0, 1.0))
        return (th_d, ph_d, th_p, ph_p), g_d, g_p, c

    def _direct(self, T_world_probe: np.ndarray, T_world_dut: np.ndarray) -> _DirectPath:
        """The direct path: poses split, range, ray angles and gains, coupling, and its power."""
        cfg = self.config
        R_p, p_p = _split(T_world_probe)
        R_d, p_d = _split(T_world_dut)
        d = p_p - p_d
        r = float(np.linalg.norm(d))
        if not r > 0:
            raise ValueError("probe aperture and DUT reference point coincide")
        angles, g_d, g_p, c = self._ray(R_d, R_p, d / r, d / r)
        c0, g_p = self._coupling(T_world_probe, R_d, p_d, r, g_d, g_p)
        free_space_db = 20.0 * math.log10(cfg.wavelength_m / (4.0 * math.pi * r))
        pol_db = 10.0 * math.log10(c * c + self._xpd * (1.0 - c * c))
        losses_db = cfg.mixer_conversion_loss_db + cfg.cable_loss_db
        direct_dbm = cfg.tx_power_dbm + g_d + g_p + free_space_db + pol_db - losses_db
        return _DirectPath(R_p, p_p, R_d, p_d, r, angles, g_d, g_p, c, c0, free_space_db, pol_db,
                           direct_dbm)

    def link_budget(self, T_world_probe: np.ndarray, T_world_dut: np.ndarray) -> LinkBudget:
        cfg = self.config
        (R_p, p_p, R_d, p_d, r, angles, g_d, g_p, c, c0, free_space_db, pol_db,
         direct_dbm) = self._direct(T_world_probe, T_world_dut)

        # Complex field sums (amplitudes relative to sqrt(P_tx) and the loss-free chain).
        a0 = abs(c0)
        co = c0 * c
        cross = c0 * math.sqrt(max(0.0, 1.0 - c * c))
        paths = [PathContribution("direct", r, 1.0, g_d, g_p, c, 0.0)]
        for amp, c_i, path in (*self._image_terms(T_world_probe, R_d, R_p, p_d, p_p, a0),
                               *self._secondary_terms(T_world_probe, T_world_dut, a0)):
            co += amp * c_i
            cross += amp * math.sqrt(max(0.0, 1.0 - c_i * c_i))
            paths.append(path)
        if len(paths) == 1:
            total_dbm = direct_dbm
        else:
            power_rel = abs(co) ** 2 + self._xpd * abs(cross) ** 2
            direct_rel = a0**2 * (c * c + self._xpd * (1.0 - c * c))
            total_dbm = direct_dbm + 10.0 * math.log10(power_rel / direct_rel)
        th_d, ph_d, th_p, ph_p = (math.degrees(a) for a in angles)
        chain_db = cfg.chain_level_error_db
        return LinkBudget(cfg.tx_power_dbm, r, th_d, ph_d, th_p, ph_p, g_d, g_p, free_space_db, pol_db,
                          cfg.mixer_conversion_loss_db, cfg.cable_loss_db, direct_dbm,
                          total_dbm - direct_dbm, total_dbm + chain_db, tuple(paths), chain_db)

    def _coupling(self, T_world_probe: np.ndarray, R_d: np.ndarray, source_m: np.ndarray,
                  length_m: float, g_d: float, g_p: float,
                  mirror: np.ndarray | None = None) -> tuple[complex, float]:
        """Complex coupling of a path of ``length_m`` from ``source_m`` and the probe gain (dBi)
        it implies. Near field: the aperture integral replaces G_probe / r (phase included) and
        the probe gain reported is the effective one, so the breakdown still adds up."""
        if self.aperture is not None:
            coupling = self.aperture.coupling(T_world_probe, source_m,
                                              self._dut_amplitude(R_d, mirror))
            return coupling, 20.0 * math.log10(max(abs(coupling), 1e-300) * length_m) - g_d
        return (10.0 ** ((g_d + g_p) / 20.0) / length_m * np.exp(-1j * self._k * length_m), g_p)

    def _image_terms(self, T_world_probe: np.ndarray, R_d: np.ndarray, R_p: np.ndarray,
                     p_d: np.ndarray, p_p: np.ndarray, a0: float):
        """(field amplitude, polarization match, PathContribution) of each single-bounce image."""
        if not self.config.multipath_enabled:
            return
        for plane in self.reflectors:
            if plane.reflection_coefficient == 0.0:
                continue
            ip = image_path(plane, p_d, p_p)
            if ip is None:
                continue
            mirror = plane.mirror_matrix()
            _, gd_i, gp_i, c_i = self._ray(R_d, R_p, ip.departure_dir, ip.arrival_dir, mirror)
            image_m = p_d - 2.0 * plane.height_m(p_d) * plane.normal
            ci, gp_i = self._coupling(T_world_probe, R_d, image_m, ip.length_m, gd_i, gp_i, mirror)
            a_i = plane.reflection_coefficient * ci
            yield a_i, c_i, PathContribution(plane.name, ip.length_m, plane.reflection_coefficient,
                                             gd_i, gp_i, c_i,
                                             20.0 * math.log10(max(abs(a_i), 1e-300) / a0))

    def _secondary_terms(self, T_world_probe: np.ndarray, T_world_dut: np.ndarray, a0: float):
        """(field amplitude, polarization match, PathContribution) of each installation scatterer."""
        for source in self.secondary_sources:
            sc = source.contribution(self, T_world_probe, T_world_dut)
            if sc is None:
                continue
            amp, c_s, length_m = sc
            yield amp, c_s, PathContribution(source.name, length_m, 1.0, math.nan, math.nan, c_s,
                                             20.0 * math.log10(max(abs(amp), 1e-300) / a0))

    def _dut_amplitude(self, R_dut: np.ndarray, mirror: np.ndarray | None = None):
        """Field amplitude (sqrt of linear gain) of the DUT toward world unit directions (n, 3);
        with ``mirror``, directions seen from an image source are mapped back to departures."""
        pattern = self.dut_pattern

        def amplitude(u_world: np.ndarray) -> np.ndarray:
            u = u_world if mirror is None else u_world @ mirror.T
            local = u @ R_dut  # rows: R_dut.T @ u
            theta = np.arccos(np.clip(local[:, 2], -1.0, 1.0))
            phi = np.arctan2(local[:, 1], local[:, 0])
            return 10.0 ** (np.asarray(pattern.gain_dbi(theta, phi), float) / 20.0)

        return amplitude

    def free_space_power_dbm(self, T_world_probe: np.ndarray, T_world_dut: np.ndarray) -> float:
        """Direct path only: the idealized free-space reference (no multipath, no noise), the
        same number as ``link_budget(...).direct_power_dbm`` without the multipath paths."""
        return self._direct(T_world_probe, T_world_dut).power_dbm

    def received_power_dbm(self, T_world_probe: np.ndarray, T_world_dut: np.ndarray,
                           rng: np.random.Generator | None = None, rbw_hz: float = DEFAULT_RBW_HZ) -> float:
        """Power reaching the analyzer (direct + multipath).

        ``rng`` None (or ``config.noise_enabled`` False): noise-free. Otherwise one reading: the
        tone plus one receiver-noise draw in ``rbw_hz`` and analyzer amplitude jitter. DUT drift is
        a process in time and lives with the virtual PXA, which knows the clock.
        """
        p_dbm = self.link_budget(T_world_probe, T_world_dut).total_power_dbm
        if rng is None or not self.config.noise_enabled:
            return p_dbm
        noise_mw = float(dbm_to_mw(noise_floor_dbm(self.config.danl_dbm_per_hz, rbw_hz)))
        return single_reading_dbm(p_dbm, noise_mw, self.config.analyzer_jitter_sigma_db, rng)
