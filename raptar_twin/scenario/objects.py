"""Where the scenario's ``[[rig.objects]]`` are (robot base frame) and what they are to the RF
model: the pose the MuJoCo scene places them at and the finite plate their RF role acts as.
numpy only."""

from __future__ import annotations

import numpy as np

from raptar_twin.geometry import euler_zyx_matrix, make_transform
from raptar_twin.rf.config import RfConfig
from raptar_twin.rf.objects import PlateScatterer
from raptar_twin.scenario.rig_spec import RigObject, RigSpec


def object_pose(obj: RigObject, sphere_centre_m) -> np.ndarray:
    """T_world_object: roll-pitch-yaw (Rz(yaw) Ry(pitch) Rx(roll)) at its position, in the base
    frame or relative to the DUT antenna frame (axes parallel to the base frame)."""
    roll, pitch, yaw = np.radians(obj.rpy_deg)
    origin = np.array(sphere_centre_m, dtype=float) if obj.frame == "dut" else np.zeros(3)
    return make_transform(euler_zyx_matrix(yaw, pitch, roll), origin + np.array(obj.position_m))


def _local_plate(obj: RigObject, towards_local: np.ndarray):
    """(centre, normal, u, v, half_u, half_v) in the object's frame. Box: its thinnest axis is the
    normal; mesh: its thinnest principal axis; cylinder and sphere: the section through the
    centre facing the DUT (their shadow as a plate)."""
    if obj.shape == "box":
        order = np.argsort(obj.size_m)[::-1]
        axes = np.eye(3)[order]
        half = np.array(obj.size_m)[order] / 2.0
        return np.zeros(3), axes[2], axes[0], axes[1], half[0], half[1]
    if obj.shape == "mesh":
        centre, axes, half = obj.mesh.load().principal_axes()
        return centre, axes[2], axes[0], axes[1], half[0], half[1]
    n = towards_local / (np.linalg.norm(towards_local) or 1.0)
    if obj.shape == "cylinder":
        axis = np.array([0.0, 0.0, 1.0])
        n = n - (n @ axis) * axis
        n = n / (np.linalg.norm(n) or 1.0) if np.linalg.norm(n) > 1e-9 else np.array([1.0, 0, 0])
        return np.zeros(3), n, axis, np.cross(n, axis), obj.length_m / 2.0, obj.radius_m
    u = np.cross(n, [0.0, 0.0, 1.0] if abs(n[2]) < 0.9 else [1.0, 0.0, 0.0])
    u = u / np.linalg.norm(u)
    return np.zeros(3), n, u, np.cross(n, u), obj.radius_m, obj.radius_m


def rf_plates(rig: RigSpec, config: RfConfig) -> tuple[PlateScatterer, ...]:
    """The objects with an RF role as plates for the RF model (world frame, nominal DUT)."""
    sphere = np.array(rig.sphere_centre_m, dtype=float)
    plates = []
    for obj in rig.objects:
        if obj.rf_role == "none" or obj.reflection_coefficient == 0.0:
            continue
        T = object_pose(obj, sphere)
        R, p = T[:3, :3], T[:3, 3]
        centre, n, u, v, hu, hv = _local_plate(obj, R.T @ (sphere - p))
        plates.append(PlateScatterer(obj.name, p + R @ centre, R @ n, R @ u, R @ v, float(hu),
                                     float(hv), obj.reflection_coefficient,
                                     config.dut_board_reflection_coefficient,
                                     config.dut_board_depth_m))
    return tuple(plates)
