"""Probe pose from a robot's *measured* joint state through the twin's kinematics.

The virtual PXA evaluates the RF model at ``pose_source.true_poses()``. On the twin that is the
physics state; with a real (or franky-sim) arm it is this adapter: forward kinematics of the arm's
measured joint positions in the nominal scene (the lab's belief of the rig). That makes
``--robot franka://HOST --analyzer twin`` a motion rehearsal whose synthetic powers follow where
the real arm actually is.

Thread-safe: the virtual PXA calls it from its server thread while the scan loop plans on the
same (cached) scene, so it poses a private ``MjData``, never the scene's shared one.
"""

from __future__ import annotations

import threading

import mujoco
import numpy as np

from raptar_twin.backends.protocols import RobotBackend
from raptar_twin.cell.scene import Scene


class MeasuredPoseSource:
    """``ProbePoseSource`` for the virtual PXA: (T_world_probe, T_world_dut) of the measured arm."""

    def __init__(self, robot: RobotBackend, scene: Scene) -> None:
        self.robot = robot
        self.scene = scene
        self._data = mujoco.MjData(scene.model)
        self._lock = threading.Lock()

    def probe_pose(self, q_rad) -> np.ndarray:
        """T_world_probe for a joint configuration (kinematics only)."""
        with self._lock:
            self._data.qpos[self.scene.qpos_adr] = np.asarray(q_rad, dtype=float)
            mujoco.mj_kinematics(self.scene.model, self._data)
            return self.scene.site_pose(self._data, self.scene.probe_site)

    def true_poses(self) -> tuple[np.ndarray, np.ndarray]:
        return self.probe_pose(self.robot.joint_positions()), self.scene.dut_pose()
