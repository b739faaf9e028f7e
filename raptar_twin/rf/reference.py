"""The idealized free-space reference: direct path only, no multipath, no noise, nominal poses.

It stands in for the paper's full-wave reference; scans are compared against it in the power
domain. Its file format lives in :mod:`raptar_twin.analysis.reference_csv`.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from raptar_twin.rf.link_budget import RfModel
from raptar_twin.rf.patterns import direction_angles


def free_space_reference(model: RfModel, points: Sequence, T_world_dut: np.ndarray,
                         probe_poses: Sequence[np.ndarray]) -> np.ndarray:
    """Reference power (dBm) at each grid point; ``probe_poses[i]`` is point i's nominal pose,
    rolled about its boresight for a cross-polar reading (the link's polarization match then
    gives that reading's reference)."""
    if len(points) != len(probe_poses):
        raise ValueError(f"{len(points)} points but {len(probe_poses)} probe poses")
    return np.array([model.free_space_power_dbm(T, T_world_dut) for T in probe_poses], dtype=float)


def dut_directions(T_world_dut: np.ndarray,
                   probe_poses: Sequence[np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
    """(theta_rad, phi_rad) of the direct path toward each probe pose in the DUT's antenna
    frame: where the link reads the DUT's pattern for that point."""
    R_d, p_d = np.asarray(T_world_dut)[:3, :3], np.asarray(T_world_dut)[:3, 3]
    angles = []
    for T in probe_poses:
        d = np.asarray(T)[:3, 3] - p_d
        angles.append(direction_angles(R_d.T @ (d / np.linalg.norm(d))))
    theta, phi = np.array(angles, dtype=float).reshape(-1, 2).T
    return theta, phi
