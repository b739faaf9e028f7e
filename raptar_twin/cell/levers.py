"""How fast any point of a geom can move per radian of each arm joint: the bound that both
certifiers (edges by conservative advancement, the wrist map's cells) rest on."""

from __future__ import annotations

import mujoco
import numpy as np


def geom_levers(m: mujoco.MjModel, joint_ids) -> tuple[np.ndarray, np.ndarray]:
    """(ngeom, 7) upper bounds of the distance from joint k's axis to any point of each geom,
    over every configuration, and the number of arm joints each geom's body sits behind.

    Joint k's anchor and joint k+1's anchor are fixed in link k, so the anchor-to-anchor lengths
    are constants; the distance from axis k to a point is at most the distance to anchor k, at
    most the sum of those lengths down the chain, plus anchor-to-geom-centre, plus the geom's
    bounding radius."""
    d = mujoco.MjData(m)
    mujoco.mj_kinematics(m, d)
    joint_ids = [int(j) for j in joint_ids]
    anchors = d.xanchor[joint_ids]
    seg = np.linalg.norm(np.diff(anchors, axis=0), axis=1)  # anchor k -> anchor k+1
    index = {j: k for k, j in enumerate(joint_ids)}
    lever = np.zeros((m.ngeom, len(joint_ids)))
    chain_len = np.zeros(m.ngeom, dtype=int)
    for g in range(m.ngeom):
        body, last = int(m.geom_bodyid[g]), -1
        while body != 0:
            for j in range(m.body_jntadr[body], m.body_jntadr[body] + m.body_jntnum[body]):
                if j in index:
                    last = max(last, index[j])
            body = int(m.body_parentid[body])
        if last < 0:
            continue  # static
        chain_len[g] = last + 1
        tail = float(np.linalg.norm(d.geom_xpos[g] - anchors[last])) + float(m.geom_rbound[g])
        for k in range(last + 1):
            lever[g, k] = float(seg[k:last].sum()) + tail
    return lever, chain_len
