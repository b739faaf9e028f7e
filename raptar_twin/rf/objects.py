"""Scenario objects with an RF role: finite plates that reflect or transmit the DUT's field.

A ``[[rig.objects]]`` entry with ``rf_role = "reflector"`` or ``"absorber"`` is, to the RF model,
a finite flat plate (its best-fit plane and extent; a curved fascia is its chord plane) with a
field reflection coefficient Gamma. Two cases, by where the DUT and the probe are:

* **Same side** (a drone body plate beside the module): a single specular bounce, as the rig's
  planes in ``rf.multipath``, kept only where the specular point lies on the plate.
* **Opposite sides** (a radar behind a bumper fascia): where the direct ray crosses the plate it
  is transmitted with ``t = sqrt(1 - Gamma^2)`` (a lossless sheet), and the wave the plate
  reflects back is reflected again by the DUT's board (``dut_board_reflection_coefficient``,
  ``dut_board_depth_m``) and transmitted: the radar-fascia standing wave. Both are a secondary
  term ``(t - 1) E_direct + Gamma Gamma_board t E_double``, so the direct path, and with it the
  free-space reference, stay the isolated antenna's.

Scalar coefficients, angle independent; the double bounce takes the direct ray's polarization
match. numpy only.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from raptar_twin.rf.multipath import PlaneReflector, image_path


@dataclass(frozen=True, eq=False)
class PlateScatterer:
    """A finite plate: centre, unit normal, in-plane unit axes and half-extents (world, m)."""

    name: str
    centre_m: np.ndarray
    normal: np.ndarray
    axis_u: np.ndarray
    axis_v: np.ndarray
    half_u_m: float
    half_v_m: float
    reflection_coefficient: float
    board_reflection_coefficient: float = -0.8
    board_depth_m: float = 0.0025

    def _on_plate(self, point: np.ndarray) -> bool:
        d = point - self.centre_m
        return abs(d @ self.axis_u) <= self.half_u_m and abs(d @ self.axis_v) <= self.half_v_m

    def _mirror(self) -> np.ndarray:
        return np.eye(3) - 2.0 * np.outer(self.normal, self.normal)

    def contribution(self, model, T_world_probe: np.ndarray, T_world_dut: np.ndarray):
        gamma = self.reflection_coefficient
        if gamma == 0.0:
            return None
        R_d, p_d = T_world_dut[:3, :3], T_world_dut[:3, 3]
        R_p, p_p = T_world_probe[:3, :3], T_world_probe[:3, 3]
        h_d = float((p_d - self.centre_m) @ self.normal)
        h_p = float((p_p - self.centre_m) @ self.normal)
        if h_d * h_p > 0.0:
            return self._reflection(model, T_world_probe, R_d, R_p, p_d, p_p, h_d)
        if h_d == h_p:
            return None
        crossing = p_d + (p_p - p_d) * (h_d / (h_d - h_p))
        if not self._on_plate(crossing):
            return None
        return self._transmission(model, T_world_probe, R_d, R_p, p_d, p_p, h_d)

    def _reflection(self, model, T_world_probe, R_d, R_p, p_d, p_p, h_d):
        plane = PlaneReflector(self.name, self.centre_m,
                               self.normal if h_d > 0 else -self.normal, self.reflection_coefficient)
        ip = image_path(plane, p_d, p_p)
        if ip is None or not self._on_plate(ip.specular_point_m):
            return None
        mirror = plane.mirror_matrix()
        _, g_d, g_p, c_i = model._ray(R_d, R_p, ip.departure_dir, ip.arrival_dir, mirror)
        image_m = p_d - 2.0 * plane.height_m(p_d) * plane.normal
        coupling, _ = model._coupling(T_world_probe, R_d, image_m, ip.length_m, g_d, g_p, mirror)
        return complex(self.reflection_coefficient * coupling), c_i, ip.length_m

    def _transmission(self, model, T_world_probe, R_d, R_p, p_d, p_p, h_d):
        gamma = self.reflection_coefficient
        t = math.sqrt(max(0.0, 1.0 - gamma * gamma))
        d = p_p - p_d
        r = float(np.linalg.norm(d))
        _, g_d, g_p, c = model._ray(R_d, R_p, d / r, d / r)
        direct, _ = model._coupling(T_world_probe, R_d, p_d, r, g_d, g_p)
        total = (t - 1.0) * direct
        # Plate -> board -> through the plate: the image of the DUT's image in the board plane.
        M_p = self._mirror()
        n_b = R_d[:, 2]
        M_b = np.eye(3) - 2.0 * np.outer(n_b, n_b)
        image1 = p_d - 2.0 * h_d * self.normal
        board_point = p_d - self.board_depth_m * n_b
        image2 = image1 - 2.0 * float((image1 - board_point) @ n_b) * n_b
        v = p_p - image2
        length = float(np.linalg.norm(v))
        h_i2 = float((image2 - self.centre_m) @ self.normal)
        h_p = float((p_p - self.centre_m) @ self.normal)
        if h_i2 * h_p < 0.0:
            crossing = image2 + v * (h_i2 / (h_i2 - h_p))
            if self._on_plate(crossing):
                arrival = v / length
                departure = M_p @ (M_b @ arrival)
                _, g_d2, g_p2, _ = model._ray(R_d, R_p, departure, arrival, M_b @ M_p)
                double, _ = model._coupling(T_world_probe, R_d, image2, length, g_d2, g_p2,
                                            M_p @ M_b)
                total += gamma * self.board_reflection_coefficient * t * double
        return complex(total), c, r
