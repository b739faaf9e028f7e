"""Where the arm really went: the flange and probe poses of a cell at journaled joints.

The one home of "forward kinematics of a record's joints": the executed reference, the twin
predictor and the bracket self-test all read the executed probe pose from here, keyed (where a
key is needed) by the records' canonical coordinate key.
"""

from __future__ import annotations

from collections.abc import Iterable
from typing import TYPE_CHECKING

import numpy as np

from raptar_twin.records import PointRecord, point_key

if TYPE_CHECKING:
    from raptar_twin.cell.scene import Scene


def poses_at_joints(scene: Scene, q_rad) -> tuple[np.ndarray, np.ndarray]:
    """(T_world_flange, T_world_probe) of ``scene`` at ``q_rad``, as copies (the scene's own
    arrays are overwritten by its next kinematics call)."""
    flange, probe = scene.fk(np.asarray(q_rad, dtype=float))
    return flange.copy(), probe.copy()


def executed_probe_poses(scene: Scene, records: Iterable[PointRecord],
                         polarization: str | None = None
                         ) -> dict[tuple[float, float, float], np.ndarray]:
    """{point_key(phi, theta, radius): T_world_probe} at each point's journaled joints (its
    last record that has them; only ``polarization``'s readings unless None)."""
    return {point_key(r.phi_deg, r.theta_deg, r.radius_m): poses_at_joints(scene, r.q_rad)[1]
            for r in records
            if r.q_rad is not None and (polarization is None or r.polarization == polarization)}
