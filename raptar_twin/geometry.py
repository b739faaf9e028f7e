"""SE(3) helpers and the scan pose chain (numpy only).

Pose chain (paper eq. 1-3), with this project's frame conventions:

    T_world_probe  = T_base_centre @ T_sphere(phi, theta, r)
    T_world_flange = T_world_probe @ inv(T_offset)

* ``T_base_centre``: robot base -> sampling-sphere centre (the DUT antenna reference point).
* ``T_sphere``: the probe aperture frame on the sphere. Probe frame convention: +z is the
  boresight (out of the aperture), +x the E-field direction. The look-at form used here is
  ``Rz(phi) Ry(theta) Rx(pi)``: its -z axis is the outward radial direction, so the boresight
  (+z) passes through the centre at every point, and +x lies along the local e_theta
  ("theta-polarized" probe, the declared polarization convention).
* ``T_offset``: flange -> probe aperture (the bracket), ``Rz(gamma) Ry(beta) Rx(alpha)``
  (Z-Y-X intrinsic) plus a translation in the flange frame.

Erratum: the paper writes the sphere rotation as ``Rz(phi) Ry(-theta)``. Its z-axis is
the radial direction mirrored through the sphere's z-axis, so for theta != 0 no constant offset
makes the probe look at the centre; :func:`paper_sphere_pose` keeps that literal form for the
test that documents the discrepancy.
"""

from __future__ import annotations

import math

import numpy as np

Matrix4 = np.ndarray  # 4x4 homogeneous transform, float64


def rot_x(angle_rad: float) -> np.ndarray:
    c, s = math.cos(angle_rad), math.sin(angle_rad)
    return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])


def rot_y(angle_rad: float) -> np.ndarray:
    c, s = math.cos(angle_rad), math.sin(angle_rad)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


def rot_z(angle_rad: float) -> np.ndarray:
    c, s = math.cos(angle_rad), math.sin(angle_rad)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def make_transform(rotation: np.ndarray | None = None, translation_m=None) -> Matrix4:
    """Homogeneous transform from a 3x3 rotation and a translation (metres)."""
    T = np.eye(4)
    if rotation is not None:
        T[:3, :3] = rotation
    if translation_m is not None:
        T[:3, 3] = np.asarray(translation_m, dtype=float)
    return T


def invert(T: Matrix4) -> Matrix4:
    """Inverse of a rigid transform (uses R^T, exact for orthonormal R)."""
    R = T[:3, :3]
    out = np.eye(4)
    out[:3, :3] = R.T
    out[:3, 3] = -R.T @ T[:3, 3]
    return out


def rotation_angle_rad(R: np.ndarray) -> float:
    """Angle of a rotation matrix (geodesic distance to identity), robust near 0 and pi."""
    # atan2 of the skew part vs the trace part stays accurate at small angles, where acos does not.
    skew = np.array([R[2, 1] - R[1, 2], R[0, 2] - R[2, 0], R[1, 0] - R[0, 1]])
    return math.atan2(0.5 * float(np.linalg.norm(skew)), 0.5 * (float(np.trace(R)) - 1.0))


def pose_error(T_a: Matrix4, T_b: Matrix4) -> tuple[float, float]:
    """(position error m, rotation error rad) between two poses."""
    dp = float(np.linalg.norm(T_a[:3, 3] - T_b[:3, 3]))
    dr = rotation_angle_rad(T_a[:3, :3].T @ T_b[:3, :3])
    return dp, dr


def euler_zyx_matrix(gamma_rad: float, beta_rad: float, alpha_rad: float) -> np.ndarray:
    """Z-Y-X intrinsic Euler rotation ``Rz(gamma) Ry(beta) Rx(alpha)``."""
    return rot_z(gamma_rad) @ rot_y(beta_rad) @ rot_x(alpha_rad)


def euler_zyx_angles(R: np.ndarray) -> tuple[float, float, float]:
    """Inverse of :func:`euler_zyx_matrix`: (gamma, beta, alpha) in rad, beta in [-pi/2, pi/2]."""
    beta = math.asin(max(-1.0, min(1.0, -float(R[2, 0]))))
    if abs(math.cos(beta)) < 1e-12:  # gimbal lock: only gamma - alpha (or +) is defined
        gamma = math.atan2(-float(R[0, 1]), float(R[1, 1]))
        return gamma, beta, 0.0
    gamma = math.atan2(float(R[1, 0]), float(R[0, 0]))
    alpha = math.atan2(float(R[2, 1]), float(R[2, 2]))
    return gamma, beta, alpha


def offset_transform(
    gamma_deg: float, beta_deg: float, alpha_deg: float, translation_m
) -> Matrix4:
    """T_offset: flange -> probe aperture frame (Z-Y-X intrinsic Euler angles in degrees)."""
    R = euler_zyx_matrix(math.radians(gamma_deg), math.radians(beta_deg), math.radians(alpha_deg))
    return make_transform(R, translation_m)


def sphere_direction(phi_deg: float, theta_deg: float) -> np.ndarray:
    """Outward unit radial vector e_r of the sampling sphere."""
    p, t = math.radians(phi_deg), math.radians(theta_deg)
    return np.array([math.sin(t) * math.cos(p), math.sin(t) * math.sin(p), math.cos(t)])


def sphere_pose(phi_deg: float, theta_deg: float, radius_m: float) -> Matrix4:
    """T_sphere (look-at intent): probe aperture frame in the sphere-centre frame.

    Position ``r * e_r``; rotation ``Rz(phi) Ry(theta) Rx(pi)``, so +z (boresight) = -e_r points at
    the centre and +x (E-field) = e_theta.
    """
    p, t = math.radians(phi_deg), math.radians(theta_deg)
    R = rot_z(p) @ rot_y(t) @ rot_x(math.pi)
    return make_transform(R, radius_m * sphere_direction(phi_deg, theta_deg))


def paper_sphere_pose(phi_deg: float, theta_deg: float, radius_m: float) -> Matrix4:
    """T_sphere exactly as the paper prints it: rotation ``Rz(phi) Ry(-theta)`` (see erratum)."""
    p, t = math.radians(phi_deg), math.radians(theta_deg)
    return make_transform(rot_z(p) @ rot_y(-t), radius_m * sphere_direction(phi_deg, theta_deg))


def probe_pose(T_base_centre: Matrix4, phi_deg: float, theta_deg: float, radius_m: float,
               roll_deg: float = 0.0) -> Matrix4:
    """Probe aperture target in the robot base frame; ``roll_deg`` rolls the probe about its
    boresight (90 deg turns its E-field from e_theta to e_phi)."""
    T = T_base_centre @ sphere_pose(phi_deg, theta_deg, radius_m)
    return T if roll_deg == 0.0 else roll_about_z(T, math.radians(roll_deg))


def flange_pose(T_world_probe: Matrix4, T_offset: Matrix4) -> Matrix4:
    """Flange target that puts the probe aperture at ``T_world_probe``."""
    return T_world_probe @ invert(T_offset)


def final_pose(
    T_base_centre: Matrix4, phi_deg: float, theta_deg: float, radius_m: float, T_offset: Matrix4
) -> Matrix4:
    """T_final (flange target) = T_base * T_sphere * T_offset^-1."""
    return flange_pose(probe_pose(T_base_centre, phi_deg, theta_deg, radius_m), T_offset)


def roll_about_z(T: Matrix4, angle_rad: float) -> Matrix4:
    """The same pose rolled about its own z-axis (the 180 deg tool-roll variant uses pi)."""
    return T @ make_transform(rot_z(angle_rad))


def boresight_miss_distance_m(T_world_probe: Matrix4, point_m) -> float:
    """Distance from ``point_m`` to the probe boresight line (the probe's +z axis)."""
    origin = T_world_probe[:3, 3]
    axis = T_world_probe[:3, 2]
    d = np.asarray(point_m, dtype=float) - origin
    return float(np.linalg.norm(d - np.dot(d, axis) * axis))


def boresight_range_m(T_world_probe: Matrix4, point_m) -> float:
    """Signed distance along the boresight from the aperture to the foot of ``point_m``."""
    d = np.asarray(point_m, dtype=float) - T_world_probe[:3, 3]
    return float(np.dot(d, T_world_probe[:3, 2]))


def quat_wxyz_from_matrix(R: np.ndarray) -> np.ndarray:
    """Unit quaternion (w, x, y, z) of a rotation matrix (Shepperd's method)."""
    m = np.asarray(R, dtype=float)
    tr = m[0, 0] + m[1, 1] + m[2, 2]
    if tr > 0:
        s = math.sqrt(tr + 1.0) * 2
        q = [0.25 * s, (m[2, 1] - m[1, 2]) / s, (m[0, 2] - m[2, 0]) / s, (m[1, 0] - m[0, 1]) / s]
    elif m[0, 0] > m[1, 1] and m[0, 0] > m[2, 2]:
        s = math.sqrt(1.0 + m[0, 0] - m[1, 1] - m[2, 2]) * 2
        q = [(m[2, 1] - m[1, 2]) / s, 0.25 * s, (m[0, 1] + m[1, 0]) / s, (m[0, 2] + m[2, 0]) / s]
    elif m[1, 1] > m[2, 2]:
        s = math.sqrt(1.0 + m[1, 1] - m[0, 0] - m[2, 2]) * 2
        q = [(m[0, 2] - m[2, 0]) / s, (m[0, 1] + m[1, 0]) / s, 0.25 * s, (m[1, 2] + m[2, 1]) / s]
    else:
        s = math.sqrt(1.0 + m[2, 2] - m[0, 0] - m[1, 1]) * 2
        q = [(m[1, 0] - m[0, 1]) / s, (m[0, 2] + m[2, 0]) / s, (m[1, 2] + m[2, 1]) / s, 0.25 * s]
    q = np.array(q)
    return q / np.linalg.norm(q)
