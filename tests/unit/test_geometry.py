"""Pose chain: SE(3) helpers, the look-at sphere pose, the bracket offset and the paper erratum."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from raptar_twin import geometry as g
from raptar_twin.scenario.grid import nominal_probe_poses, scan_points
from raptar_twin.scenario.loader import load_scenario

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


# --- Added to pin down behaviours that mutation testing showed unchecked -------------------------

def _random_rotations(n: int, seed: int) -> list[np.ndarray]:
    """Uniform random rotations from unit quaternions, built here by Rodrigues' formula."""
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(n):
        axis = rng.normal(size=3)
        axis /= np.linalg.norm(axis)
        angle = rng.uniform(-math.pi, math.pi)
        out.append(_axis_angle_matrix(axis, angle))
    return out


def _axis_angle_matrix(axis, angle: float) -> np.ndarray:
    k = np.asarray(axis, dtype=float) / np.linalg.norm(axis)
    K = np.array([[0.0, -k[2], k[1]], [k[2], 0.0, -k[0]], [-k[1], k[0], 0.0]])
    return np.eye(3) + math.sin(angle) * K + (1 - math.cos(angle)) * K @ K


def _quat_rotate(q, v) -> np.ndarray:
    """Rotate v by the unit quaternion q = (w, x, y, z): v' = v + 2w (u x v) + 2 u x (u x v)."""
    w, u = q[0], np.asarray(q[1:])
    return v + 2 * w * np.cross(u, v) + 2 * np.cross(u, np.cross(u, v))


def _dominant_component(R) -> int:
    """0..3 = w, x, y, z: which quaternion component is largest in magnitude (trace formulas)."""
    tr = np.trace(R)
    return int(np.argmax([1 + tr, 1 + 2 * R[0, 0] - tr, 1 + 2 * R[1, 1] - tr, 1 + 2 * R[2, 2] - tr]))


def _branch_cases() -> list[np.ndarray]:
    """Random rotations, plus near-pi rotations about axes close to x, y and z (every branch)."""
    rng = np.random.default_rng(20261215)
    cases = _random_rotations(400, seed=7)
    for axis in np.eye(3):
        for _ in range(20):
            n = axis + 0.2 * rng.normal(size=3)
            cases.append(_axis_angle_matrix(n, rng.uniform(0.7, 1.0) * math.pi * rng.choice([-1, 1])))
    for angle in (math.pi, 2 * math.pi / 3, math.pi / 2):  # exact trace boundaries
        cases += [_axis_angle_matrix(a, angle) for a in np.eye(3)]
        cases.append(_axis_angle_matrix([1.0, 1.0, 1.0], angle))
    return cases


def test_quaternion_matches_mujoco_and_rotates_vectors_for_every_branch():
    import mujoco

    cases = _branch_cases()
    assert {_dominant_component(R) for R in cases} == {0, 1, 2, 3}
    rng = np.random.default_rng(3)
    for R in cases:
        q = g.quat_wxyz_from_matrix(R)
        assert float(np.linalg.norm(q)) == pytest.approx(1.0, abs=1e-15)
        out = np.zeros(9)
        mujoco.mju_quat2Mat(out, q)
        np.testing.assert_allclose(out.reshape(3, 3), R, atol=1e-12)
        v = rng.normal(size=3)
        np.testing.assert_allclose(_quat_rotate(q, v), R @ v, atol=1e-12)


def test_quaternion_of_a_slightly_non_orthonormal_matrix_is_still_unit():
    rng = np.random.default_rng(11)
    for R in _random_rotations(50, seed=12):
        noisy = R + 1e-6 * rng.normal(size=(3, 3))
        q = g.quat_wxyz_from_matrix(noisy)
        assert float(np.linalg.norm(q)) == pytest.approx(1.0, abs=1e-14)
        out = np.zeros(9)
        import mujoco

        mujoco.mju_quat2Mat(out, q)
        np.testing.assert_allclose(out.reshape(3, 3), R, atol=1e-5)


def test_rotation_angle_about_arbitrary_axes_matches_the_trace_formula():
    rng = np.random.default_rng(5)
    for _ in range(300):
        axis = rng.normal(size=3)
        angle = rng.uniform(0.0, math.pi)
        R = _axis_angle_matrix(axis, angle)
        expected = math.acos(max(-1.0, min(1.0, (np.trace(R) - 1) / 2)))
        assert g.rotation_angle_rad(R) == pytest.approx(angle, abs=1e-9)
        assert g.rotation_angle_rad(R) == pytest.approx(expected, abs=1e-7)
        assert g.rotation_angle_rad(R.T) == pytest.approx(angle, abs=1e-9)


@pytest.mark.parametrize("beta_deg", [90.0, -90.0])
@pytest.mark.parametrize("gamma_deg,alpha_deg", [(30.0, 0.0), (-120.0, 45.0), (10.0, -170.0),
                                                  (179.0, 179.0)])
def test_zyx_euler_round_trip_at_gimbal_lock(gamma_deg, beta_deg, alpha_deg):
    R = g.euler_zyx_matrix(*map(math.radians, (gamma_deg, beta_deg, alpha_deg)))
    gamma, beta, alpha = g.euler_zyx_angles(R)
    assert beta == pytest.approx(math.radians(beta_deg), abs=1e-12)
    assert alpha == 0.0  # the convention: all of the free angle goes into gamma
    np.testing.assert_allclose(g.euler_zyx_matrix(gamma, beta, alpha), R, atol=1e-12)
    # Only gamma -/+ alpha is defined there; hand-computed: sin(beta) = +1 -> gamma - alpha.
    combined = gamma_deg - alpha_deg if beta_deg > 0 else gamma_deg + alpha_deg
    assert math.cos(gamma - math.radians(combined)) == pytest.approx(1.0, abs=1e-12)


@pytest.mark.parametrize("sign", [1.0, -1.0])
def test_zyx_euler_angles_tolerate_round_off_past_gimbal_lock(sign):
    R = g.euler_zyx_matrix(0.3, sign * math.pi / 2, 0.0)
    R[2, 0] = -sign * (1.0 + 2.2e-16)  # |sin(beta)| one ulp above 1, as from a composed product
    gamma, beta, alpha = g.euler_zyx_angles(R)
    assert beta == sign * math.pi / 2
    np.testing.assert_allclose(g.euler_zyx_matrix(gamma, beta, alpha), R, atol=1e-12)


def test_offset_transform_matches_a_hand_built_matrix():
    gamma, beta, alpha = 90.0, 90.0, 90.0  # each a quarter turn: the product is a permutation
    t = (0.01, -0.02, 0.03)
    T = g.offset_transform(gamma, beta, alpha, t)
    # Rz(90) Ry(90) Rx(90), multiplied out by hand: flange x -> -z, y -> y, z -> x.
    expected = np.eye(4)
    expected[:3, :3] = [[0, 0, 1], [0, 1, 0], [-1, 0, 0]]
    expected[:3, 3] = t
    np.testing.assert_allclose(T, expected, atol=1e-15)
    # A general one, checked by its action on the flange axes and the origin.
    T = g.offset_transform(-100.0, 0.5, -0.5, (0.035, -0.035, 0.05))
    np.testing.assert_allclose(T[:3, 3], [0.035, -0.035, 0.05], atol=0)
    np.testing.assert_allclose(T[3], [0, 0, 0, 1], atol=0)
    gm, bt, al = map(math.radians, (-100.0, 0.5, -0.5))
    x_axis = np.array([math.cos(gm) * math.cos(bt), math.sin(gm) * math.cos(bt), -math.sin(bt)])
    np.testing.assert_allclose(T[:3, 0], x_axis, atol=1e-15)
    assert _is_rotation(T[:3, :3])


def test_pose_error_on_known_perturbations():
    rng = np.random.default_rng(9)
    for R in _random_rotations(30, seed=10):
        base = g.make_transform(R, rng.normal(size=3))
        axis = rng.normal(size=3)
        angle = rng.uniform(0.0, 3.0)
        shift = rng.normal(size=3) * 0.01
        moved = g.make_transform(R @ _axis_angle_matrix(axis, angle), base[:3, 3] + shift)
        dp, dr = g.pose_error(base, moved)
        assert dp == pytest.approx(float(np.linalg.norm(shift)), abs=1e-15)
        assert dr == pytest.approx(angle, abs=1e-9)
        assert g.pose_error(moved, base) == pytest.approx((dp, dr), abs=1e-9)


def _matrix_from_quat(q) -> np.ndarray:
    """Standard unit-quaternion (w, x, y, z) -> rotation matrix, written out here."""
    w, x, y, z = q
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
        [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
        [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
    ])


def _near_degenerate_quaternions() -> list[np.ndarray]:
    """One dominant component, the others small (but above round-off), mixed or zero, in every
    position: a branch picked for a small component divides by ~0 and loses precision."""
    import itertools

    out = []
    for values in ([1.0, 1e-6, 3e-7, 0.0], [1.0, 0.4, 1e-6, 2e-7], [0.9, 0.3, 0.3, 1e-5],
                   [0.7, 0.6, 1e-6, 0.0], [0.55, 0.5, 0.45, 1e-6], [1.0, 1e-4, 1e-4, 1e-4]):
        for perm in set(itertools.permutations(values)):
            for signs in ([1, 1, 1, 1], [1, -1, 1, -1], [-1, 1, -1, -1]):
                q = np.array(perm) * signs
                out.append(q / np.linalg.norm(q))
    return out


def test_quaternion_is_exact_for_nearly_degenerate_rotations_in_every_branch():
    for q in _near_degenerate_quaternions():
        got = g.quat_wxyz_from_matrix(_matrix_from_quat(q))
        sign = 1.0 if float(np.dot(got, q)) >= 0 else -1.0
        np.testing.assert_allclose(sign * got, q, rtol=0, atol=1e-12,
                                   err_msg=f"quaternion {q}")
