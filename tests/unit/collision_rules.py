"""The checker's rules from first principles, for the collision tests: exact pair distances and
the pairs a model's collision pass reports."""

from __future__ import annotations

import mujoco
import numpy as np


def free_by_pair_distances(checker, q, pairs=None) -> bool:
    """Every checked pair (or these) at least its threshold apart by exact distance
    (mj_geomDistance), whatever MuJoCo's contact generation does."""
    m, d = checker.model, checker.data
    d.qpos[checker.scene.qpos_adr] = q
    mujoco.mj_kinematics(m, d)
    fromto = np.zeros(6)
    for a, b in checker.pairs if pairs is None else pairs:
        threshold = checker._threshold[a, b]
        if mujoco.mj_geomDistance(m, d, a, b, threshold + 0.01, fromto) < threshold:
            return False
    return True


def reported_pairs(checker, m: mujoco.MjModel, q) -> set[frozenset[str]]:
    """The geom pairs (by name) one collision pass of model ``m`` reports at configuration q."""
    names = checker.geom_names
    d = mujoco.MjData(m)
    d.qpos[checker.scene.qpos_adr] = q
    mujoco.mj_kinematics(m, d)
    mujoco.mj_collision(m, d)
    return {frozenset((names[a], names[b])) for a, b in d.contact.geom}
