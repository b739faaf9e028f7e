"""The idealized free-space reference: direct path only, no multipath, no noise, nominal poses.

It stands in for the paper's full-wave reference; scans are compared against it in the power
domain. Its file format lives in :mod:`raptar_twin.analysis.reference_csv`.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from raptar_twin.rf.link_budget import RfModel


def free_space_reference(model: RfModel, points: Sequence, T_world_dut: np.ndarray,
                         probe_poses: Sequence[np.ndarray]) -> np.ndarray:
    """Reference power (dBm) at each grid point; ``probe_poses[i]`` is point i's nominal pose,
    rolled about its boresight for a cross-polar reading (the link's polarization match then
    gives that reading's reference)."""
    if len(points) != len(probe_poses):
        raise ValueError(f"{len(points)} points but {len(probe_poses)} probe poses")
    return np.array([model.free_space_power_dbm(T, T_world_dut) for T in probe_poses], dtype=float)
