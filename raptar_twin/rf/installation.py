"""Installation effects: what the installed DUT and the probe add to the isolated-antenna link.

The idealized free-space reference is the isolated DUT antenna seen by the probe (direct path).
In the cell the DUT sits on a small board on its fixture, and a metal horn faces it a few
centimetres away. Two physical mechanisms, both scatterers the reference does not contain, are
modelled as secondary sources added coherently to the direct field (``RfModel.link_budget``):

* **Board-edge diffraction** (:class:`BoardEdgeDiffraction`). The patch's grazing field is
  diffracted by the edges of the ground plane (the fixture top, 40 x 35 mm, antenna off centre).
  Each edge is a line of secondary sources; by the stationary-phase evaluation of the UTD
  half-plane result (grazing incidence) each element ``dl`` re-radiates the incident field with
  ``sigma = -F dl / (4 pi)``, ``F = sec(phi / 2)`` (phi from the top face, capped near the shadow
  boundary). Only the field component normal to the board (the "hard" case) survives grazing on a
  conductor: the incident amplitude is weighted by ``|cos|`` of the edge azimuth from the E-plane
  (E-plane edges diffract, H-plane edges barely do). ``edge_diffraction_coefficient`` scales F
  (1 = perfectly conducting knife edge; a real PCB edge with dielectric and solder mask is lower).
* **Embedded-element effect** (:class:`ParasiticElements`). The radar module's three Rx
  patches sit 0.5-1.2 lambda from the Tx patch; terminated, they pick up part of its field
  through mutual coupling (``dut_parasitic_coupling_db``, phase delayed along the package
  substrate) and re-radiate it with their own element pattern, so the installed Tx pattern
  ripples around the isolated one the reference uses.
* **Probe-DUT multiple reflection** (:class:`ProbeBoardReflection`). Part of the wave reaching
  the horn is re-scattered (aperture mismatch + flange/rim structural scattering,
  ``probe_reflection_coefficient``), reflected by the board (``dut_board_reflection_coefficient``)
  and received again: a standing wave between aperture and board with period lambda / 2 in the
  probe height, from the DUT's double image (aperture plane, then board plane), restricted to
  rays that hit both finite plates. It matters near broadside at short range and vanishes as the
  probe tilts away (the return misses the aperture).

Both are evaluated with the near-field aperture probe when ``near_field_enabled`` (coarser node
rule: secondary terms are 20-40 dB below the direct one), else with the far-field probe pattern.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from raptar_twin.rf.config import RfConfig
from raptar_twin.rf.near_field import ApertureProbe
from raptar_twin.rf.patterns import direction_angles

if TYPE_CHECKING:
    from raptar_twin.rf.link_budget import RfModel

# Secondary-source spacing along an edge: well below lambda / 2 so the line sum reproduces the
# stationary-phase (edge) result instead of aliasing.
EDGE_SPACING_WAVELENGTHS = 0.3
# UTD's sec(phi/2) diverges at the incident shadow boundary (observation along the board's
# continuation); the transition function keeps it finite. Cap it where the probe never is.
EDGE_FACTOR_MAX = 3.0
# Approximate BGT60TR13C antenna layout (DUT frame, from its Tx patch, metres): the three Rx
# patches in an L with lambda/2 pitch beside the Tx patch, as on the datasheet's package drawing.
MODULE_RX_POSITIONS_M = ((3.5e-3, 0.0), (6.0e-3, 0.0), (3.5e-3, 2.5e-3))
# Effective permittivity of the package's surface path (mutual-coupling phase delay).
PACKAGE_EPS_EFF = 2.6
# Below this coupling the parasitic terms are switched off.
PARASITIC_OFF_DB = -99.0
# The probe-side reflector of the standing wave: the aperture plus its wall rim.
PROBE_RIM_M = 0.002
# Node rules of the aperture for the secondary terms (coarser than the direct path's).
SECONDARY_NODES_E = 10
SECONDARY_NODES_H = 12


@dataclass(frozen=True)
class BoardGeometry:
    """The DUT's ground plane in the DUT antenna frame: a rectangle at z = ``-depth_m``."""

    x_min_m: float
    x_max_m: float
    y_min_m: float
    y_max_m: float
    depth_m: float

    @classmethod
    def from_config(cls, c: RfConfig) -> BoardGeometry:
        hx, hy = c.dut_board_size_x_m / 2.0, c.dut_board_size_y_m / 2.0
        return cls(c.dut_board_centre_x_m - hx, c.dut_board_centre_x_m + hx,
                   c.dut_board_centre_y_m - hy, c.dut_board_centre_y_m + hy, c.dut_board_depth_m)

    def contains(self, x: np.ndarray, y: np.ndarray) -> np.ndarray:
        return (x >= self.x_min_m) & (x <= self.x_max_m) & (y >= self.y_min_m) & (y <= self.y_max_m)


def _direct_copol(model: RfModel, T_world_probe: np.ndarray, T_world_dut: np.ndarray) -> float:
    d = T_world_probe[:3, 3] - T_world_dut[:3, 3]
    u = d / np.linalg.norm(d)
    return model._ray(T_world_dut[:3, :3], T_world_probe[:3, :3], u, u)[3]


class BoardEdgeDiffraction:
    """Diffraction by the four ground-plane edges (see module docstring)."""

    name = "board_edges"

    def __init__(self, config: RfConfig, board: BoardGeometry, probe: ApertureProbe | None) -> None:
        self.coefficient = config.edge_diffraction_coefficient
        self.k = 2.0 * math.pi / config.wavelength_m
        self.probe = probe
        step = EDGE_SPACING_WAVELENGTHS * config.wavelength_m
        pts, normals, dls = [], [], []
        b = board
        z = -b.depth_m
        for (x0, y0), (x1, y1), n_out in (((b.x_max_m, b.y_min_m), (b.x_max_m, b.y_max_m), (1, 0)),
                                          ((b.x_min_m, b.y_min_m), (b.x_min_m, b.y_max_m), (-1, 0)),
                                          ((b.x_min_m, b.y_max_m), (b.x_max_m, b.y_max_m), (0, 1)),
                                          ((b.x_min_m, b.y_min_m), (b.x_max_m, b.y_min_m), (0, -1))):
            length = math.hypot(x1 - x0, y1 - y0)
            n = max(2, math.ceil(length / step))
            t = (np.arange(n) + 0.5) / n
            pts.append(np.stack([x0 + t * (x1 - x0), y0 + t * (y1 - y0), np.full(n, z)], axis=1))
            normals.append(np.tile([n_out[0], n_out[1], 0.0], (n, 1)))
            dls.append(np.full(n, length / n))
        self.points_local = np.concatenate(pts)  # DUT frame
        self.normals_local = np.concatenate(normals)
        self.dl_m = np.concatenate(dls)

    def contribution(self, model: RfModel, T_world_probe: np.ndarray, T_world_dut: np.ndarray):
        if self.coefficient == 0.0:
            return None
        R_d, p_d = T_world_dut[:3, :3], T_world_dut[:3, 3]
        p_p = T_world_probe[:3, 3]
        q_world = p_d + self.points_local @ R_d.T
        # Incident field at each edge element: DUT pattern toward it, hard-polarization weight.
        s_in = self.points_local
        s_len = np.linalg.norm(s_in, axis=1)
        u_in = s_in / s_len[:, None]
        theta = np.arccos(np.clip(u_in[:, 2], -1.0, 1.0))
        phi = np.arctan2(u_in[:, 1], u_in[:, 0])
        amp_in = 10.0 ** (np.asarray(model.dut_pattern.gain_dbi(theta, phi), float) / 20.0)
        hard = np.abs(u_in[:, 0]) / np.maximum(np.hypot(u_in[:, 0], u_in[:, 1]), 1e-12)
        e_edge = amp_in * hard * np.exp(-1j * self.k * s_len) / s_len
        # Diffraction factor toward the probe: phi measured from the top face (pointing inward).
        obs = (p_p - q_world) @ R_d  # edge -> probe, DUT frame
        obs_len = np.linalg.norm(obs, axis=1)
        o = obs / obs_len[:, None]
        inward = -self.normals_local
        cos_phi = np.clip(np.sum(o * inward, axis=1), -1.0, 1.0)
        above = o[:, 2] > 0.0
        half = np.arccos(cos_phi) / 2.0
        factor = np.minimum(1.0 / np.maximum(np.cos(half), 1e-9), EDGE_FACTOR_MAX)
        sigma = -self.coefficient * factor * self.dl_m / (4.0 * math.pi)
        amp = np.where(above, e_edge * sigma, 0.0)
        if not np.any(amp != 0.0):
            return None
        if self.probe is not None:
            keep = amp != 0
            total = complex(np.sum(self.probe.coupling_many(T_world_probe, q_world[keep], amp[keep])))
        else:
            R_p = T_world_probe[:3, :3]
            total = 0j
            for q, a, L in zip(q_world, amp, obs_len):
                if a == 0:
                    continue
                th, ph = direction_angles(R_p.T @ ((q - p_p) / L))
                g = 10.0 ** (float(model.probe_pattern.gain_dbi(th, ph)) / 20.0)
                total += a * g * np.exp(-1j * self.k * L) / L
        return complex(total), _direct_copol(model, T_world_probe, T_world_dut), float(np.mean(s_len + obs_len))


class ParasiticElements:
    """Re-radiation by the module's terminated Rx patches (see module docstring)."""

    name = "parasitic_rx"

    def __init__(self, config: RfConfig, probe: ApertureProbe | None) -> None:
        k = 2.0 * math.pi / config.wavelength_m
        self.k = k
        self.probe = probe
        self.positions_local = np.array([(x, y, 0.0) for x, y in MODULE_RX_POSITIONS_M])
        d = np.linalg.norm(self.positions_local, axis=1)
        rho = 10.0 ** (config.dut_parasitic_coupling_db / 20.0)
        self.excitation = rho * np.exp(-1j * k * math.sqrt(PACKAGE_EPS_EFF) * d)

    def contribution(self, model: RfModel, T_world_probe: np.ndarray, T_world_dut: np.ndarray):
        R_d, p_d = T_world_dut[:3, :3], T_world_dut[:3, 3]
        total = 0j
        for pos, exc in zip(self.positions_local, self.excitation):
            src = p_d + R_d @ pos
            if self.probe is not None:
                total += exc * self.probe.coupling(T_world_probe, src, model._dut_amplitude(R_d))
            else:
                d = T_world_probe[:3, 3] - src
                L = float(np.linalg.norm(d))
                _, g_d, g_p, _ = model._ray(R_d, T_world_probe[:3, :3], d / L, d / L)
                total += exc * 10.0 ** ((g_d + g_p) / 20.0) / L * np.exp(-1j * self.k * L)
        r = float(np.linalg.norm(T_world_probe[:3, 3] - p_d))
        return complex(total), _direct_copol(model, T_world_probe, T_world_dut), r


class ProbeBoardReflection:
    """Standing wave between the horn aperture and the DUT board (see module docstring).

    Image theory with two finite plates: the DUT's image in the aperture plane (the probe-side
    reflector: aperture plus rim, ``PROBE_RIM_M`` beyond the aperture edges), then that image's
    image in the board plane, is the source of the doubly reflected wave. Each aperture node
    receives it only if its unfolded ray hits both plates inside their extents, so the term fades
    out as the probe tilts away from broadside or moves off the board.
    """

    name = "probe_board"

    def __init__(self, config: RfConfig, board: BoardGeometry, probe: ApertureProbe) -> None:
        self.gamma = config.probe_reflection_coefficient * config.dut_board_reflection_coefficient
        self.board = board
        self.probe = probe  # coarse node rule
        self.half_e_m = config.horn_aperture_e_m / 2.0 + PROBE_RIM_M
        self.half_h_m = config.horn_aperture_h_m / 2.0 + PROBE_RIM_M

    def contribution(self, model: RfModel, T_world_probe: np.ndarray, T_world_dut: np.ndarray):
        if self.gamma == 0.0:
            return None
        R_d, p_d = T_world_dut[:3, :3], T_world_dut[:3, 3]
        R_p, p_p = T_world_probe[:3, :3], T_world_probe[:3, 3]
        n_b = R_d[:, 2]
        o_b = p_d - self.board.depth_m * n_b
        n_s = R_p[:, 2]  # aperture plane normal, toward the DUT
        h_dut = float((p_d - p_p) @ n_s)
        if h_dut <= 0.0:
            return None
        M_s = np.eye(3) - 2.0 * np.outer(n_s, n_s)
        M_b = np.eye(3) - 2.0 * np.outer(n_b, n_b)
        image1 = p_d - 2.0 * h_dut * n_s
        image2 = image1 - 2.0 * float((image1 - o_b) @ n_b) * n_b
        q = self.probe.element_positions(T_world_probe)
        # Node heights above the board must be positive (the probe is above the board).
        h_q = (q - o_b) @ n_b
        h_i2 = float((image2 - o_b) @ n_b)
        if np.any(h_q <= 0.0) or h_i2 >= 0.0:
            return None
        # Board hit: where image2 -> node crosses the board plane.
        t_b = (-h_i2) / (h_q - h_i2)
        hit_b = image2 + t_b[:, None] * (q - image2)
        local_b = (hit_b - p_d) @ R_d
        on_board = self.board.contains(local_b[:, 0], local_b[:, 1])
        # Probe-side hit: where image1 -> (board hit) crosses the aperture plane.
        g1 = float((image1 - p_p) @ n_s)
        g2 = (hit_b - p_p) @ n_s
        t_s = g1 / (g1 - g2)
        hit_s = image1 + t_s[:, None] * (hit_b - image1)
        local_s = (hit_s - p_p) @ R_p
        on_probe = (np.abs(local_s[:, 0]) <= self.half_e_m) & (np.abs(local_s[:, 1]) <= self.half_h_m)
        mask = on_board & on_probe & (t_s > 0.0) & (t_s < 1.0)
        if not np.any(mask):
            return None
        v = q - image2
        u = v / np.linalg.norm(v, axis=1)[:, None]
        departure = u @ (M_s @ M_b).T  # unfold both mirrors back to the DUT's departure direction
        local = departure @ R_d
        theta = np.arccos(np.clip(local[:, 2], -1.0, 1.0))
        phi = np.arctan2(local[:, 1], local[:, 0])
        amp = 10.0 ** (np.asarray(model.dut_pattern.gain_dbi(theta, phi), float) / 20.0) * mask
        c = self.probe.coupling(T_world_probe, image2, amp)
        length = float(np.linalg.norm(p_p - image2))
        return complex(self.gamma * c), _direct_copol(model, T_world_probe, T_world_dut), length


def installation_sources(config: RfConfig) -> tuple:
    """The secondary sources a config asks for (none by default)."""
    if not config.installation_effects_enabled:
        return ()
    board = BoardGeometry.from_config(config)
    coarse = None
    if config.near_field_enabled:
        coarse = ApertureProbe(config.horn_aperture_e_m, config.horn_aperture_h_m, config.freq_hz,
                               config.horn_flare_e_m, config.horn_flare_h_m,
                               nodes_e=SECONDARY_NODES_E, nodes_h=SECONDARY_NODES_H)
    sources: list = [BoardEdgeDiffraction(config, board, coarse)]
    if config.dut_parasitic_coupling_db > PARASITIC_OFF_DB:
        sources.append(ParasiticElements(config, coarse))
    if coarse is not None and config.probe_reflection_coefficient * config.dut_board_reflection_coefficient:
        sources.append(ProbeBoardReflection(config, board, coarse))
    return tuple(sources)
