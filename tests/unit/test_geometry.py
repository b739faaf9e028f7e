"""Pose chain: SE(3) helpers, the look-at sphere pose, the bracket offset and the paper erratum."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from raptar_twin import geometry as g
from raptar_twin.scenario.grid import nominal_probe_poses, scan_points
from raptar_twin.scenario.spec import load_scenario

from ..conftest import shipped_scenarios

LOOK_AT_TOL_M = 1e-9
ROUND_TRIP_TOL_RAD = 1e-9

phis = st.floats(0.0, 360.0, exclude_max=True)
thetas = st.floats(0.0, 90.0)
radii = st.floats(0.01, 1.0)
angles = st.floats(-180.0, 180.0)


def _is_rotation(R):
    return np.allclose(R.T @ R, np.eye(3), atol=1e-12) and math.isclose(np.linalg.det(R), 1.0,
                                                                         abs_tol=1e-12)


@pytest.mark.parametrize("path", shipped_scenarios(), ids=lambda p: p.stem)
def test_every_shipped_point_looks_at_the_centre(path):
    scenario = load_scenario(path)
    centre = np.array(scenario.rig.sphere_centre_m)
    for point, T in zip(scan_points(scenario.grid), nominal_probe_poses(scenario)):
        assert _is_rotation(T[:3, :3])
        assert g.boresight_miss_distance_m(T, centre) < LOOK_AT_TOL_M
        assert abs(float(np.linalg.norm(T[:3, 3] - centre)) - point.radius_m) < LOOK_AT_TOL_M
        # The centre lies ahead of the aperture (boresight +z points inward), at distance r.
        assert abs(g.boresight_range_m(T, centre) - point.radius_m) < LOOK_AT_TOL_M


@given(phis, thetas, radii)
def test_look_at_property_and_theta_polarization(phi, theta, r):
    T = g.sphere_pose(phi, theta, r)
    assert g.boresight_miss_distance_m(T, np.zeros(3)) < LOOK_AT_TOL_M
    assert abs(g.boresight_range_m(T, np.zeros(3)) - r) < LOOK_AT_TOL_M
    p, t = math.radians(phi), math.radians(theta)
    e_theta = np.array([math.cos(t) * math.cos(p), math.cos(t) * math.sin(p), -math.sin(t)])
    np.testing.assert_allclose(T[:3, 0], e_theta, atol=1e-12)  # declared polarization convention


@given(phis, st.floats(1.0, 89.0), radii)
def test_paper_form_is_mirrored_and_misses_the_centre(phi, theta, r):
    """Erratum: Rz(phi) Ry(-theta)'s z-axis is e_r mirrored through the sphere axis."""
    T = g.paper_sphere_pose(phi, theta, r)
    e_r = g.sphere_direction(phi, theta)
    mirrored = np.array([-e_r[0], -e_r[1], e_r[2]])
    np.testing.assert_allclose(T[:3, 2], mirrored, atol=1e-12)
    # Neither +z nor -z of the paper frame passes through the centre (miss = r sin(2 theta)).
    miss = g.boresight_miss_distance_m(T, np.zeros(3))
    assert miss == pytest.approx(r * abs(math.sin(2 * math.radians(theta))), abs=1e-12)
    if 2 < theta < 88:
        assert miss > 1e-3 * r


def test_paper_form_agrees_at_the_pole():
    T_paper = g.paper_sphere_pose(30.0, 0.0, 0.05)
    T_ours = g.sphere_pose(30.0, 0.0, 0.05)
    np.testing.assert_allclose(T_paper[:3, 3], T_ours[:3, 3], atol=1e-15)
    np.testing.assert_allclose(T_paper[:3, 2], -T_ours[:3, 2], atol=1e-12)


@given(st.floats(-179.0, 179.0), st.floats(-89.0, 89.0), st.floats(-179.0, 179.0))
def test_zyx_euler_round_trip(gamma, beta, alpha):
    R = g.euler_zyx_matrix(*map(math.radians, (gamma, beta, alpha)))
    assert _is_rotation(R)
    back = g.euler_zyx_angles(R)
    np.testing.assert_allclose(np.degrees(back), [gamma, beta, alpha], atol=1e-7)
    np.testing.assert_allclose(g.euler_zyx_matrix(*back), R, atol=1e-12)


def test_zyx_is_intrinsic_order():
    R = g.euler_zyx_matrix(math.radians(-100), math.radians(3), math.radians(-2))
    expected = g.rot_z(math.radians(-100)) @ g.rot_y(math.radians(3)) @ g.rot_x(math.radians(-2))
    np.testing.assert_allclose(R, expected, atol=1e-15)


@settings(max_examples=50)
@given(angles, angles, angles, st.tuples(*[st.floats(-0.1, 0.1)] * 3))
def test_se3_group_axioms(a, b, c, t):
    T = g.make_transform(g.euler_zyx_matrix(*map(math.radians, (a, b, c))), t)
    U = g.offset_transform(b, c, a, t[::-1])
    np.testing.assert_allclose(T @ g.invert(T), np.eye(4), atol=1e-12)
    np.testing.assert_allclose(g.invert(T @ U), g.invert(U) @ g.invert(T), atol=1e-12)
    # A known perturbation in T's own frame: a translation and a rotation about x.
    delta = np.array([t[2], t[0], t[1]])
    twist = math.radians(a) / 10.0
    dp, dr = g.pose_error(T, T @ g.make_transform(g.rot_x(twist), delta))
    assert dp == pytest.approx(float(np.linalg.norm(delta)), abs=1e-12)
    assert dr == pytest.approx(abs(twist), abs=1e-7)


def test_final_pose_puts_probe_on_target():
    T_offset = g.offset_transform(-100.0, 0.5, -0.5, (0.035, -0.035, 0.05))
    T_centre = g.make_transform(None, (0.44, 0.17, 0.125))
    T_flange = g.final_pose(T_centre, 40.0, 30.0, 0.05, T_offset)
    T_probe = T_flange @ T_offset
    np.testing.assert_allclose(T_probe, g.probe_pose(T_centre, 40.0, 30.0, 0.05), atol=1e-15)
    # Independently: the aperture sits r along the radial direction and looks at the centre.
    p, th = math.radians(40.0), math.radians(30.0)
    radial = np.array([math.sin(th) * math.cos(p), math.sin(th) * math.sin(p), math.cos(th)])
    np.testing.assert_allclose(T_probe[:3, 3], np.array([0.44, 0.17, 0.125]) + 0.05 * radial,
                               atol=1e-15)
    np.testing.assert_allclose(T_probe[:3, 2], -radial, atol=1e-12)


@given(st.floats(-math.pi, math.pi))
def test_rotation_angle_is_accurate_for_small_angles(angle):
    assert g.rotation_angle_rad(g.rot_x(angle)) == pytest.approx(abs(angle), abs=1e-12)


def test_quaternion_matches_matrix():
    import mujoco

    for R in (np.eye(3), g.rot_x(math.pi), g.euler_zyx_matrix(2.0, -0.7, 3.0), g.rot_y(-math.pi)):
        q = g.quat_wxyz_from_matrix(R)
        out = np.zeros(9)
        mujoco.mju_quat2Mat(out, q)
        np.testing.assert_allclose(out.reshape(3, 3), R, atol=1e-12)
