"""The project's own Panda MJCF: kinematics, limits, inertias, collision primitives, control, attachment.

Cross-checks against ``../shared/panda_reference`` (an independent Panda MJCF with meshes) skip
cleanly when that directory is absent; the checks against frankik and the datasheet always run.

frankik's frame: ``frankik.fk(q)`` is the Franka Hand TCP, i.e.
``fk(q) == T_flange(q) @ Rz(-pi/4) @ Tz(0.1034)`` exactly (verified below at 1e-6 over 1,000
configurations). ``frankik.FrankaKinematics.FrankaHandTCPOffset`` is that same transform with
cos(pi/4) rounded to 0.707 (not orthonormal at the 1e-4 level), so code that converts between
the flange and frankik's frame must use the exact ``T_FLANGE_TO_HAND_TCP`` below, not the constant.
"""

from __future__ import annotations

import os
from pathlib import Path

import frankik
import mujoco
import numpy as np
import pytest

from raptar_twin.arm import (
    FR3,
    HOME_Q_RAD,
    PANDA,
    PANDA_MJCF_PATH,
    PROFILES,
    get_profile,
)

REPO_ROOT = Path(__file__).resolve().parents[2]
REFERENCE_DIR = REPO_ROOT.parent / "shared" / "panda_reference"

N_FK_SAMPLES = 1000
FK_POS_TOL_M = 1e-6
FK_ROT_TOL_RAD = 1e-6
LIMIT_TOL_RAD = 1e-12
MASS_TOL_KG = 1e-6
INERTIA_TOL = 1e-6  # kg m^2 and m, principal moments and centre of mass
CONTAINMENT_TOL_M = 3e-3  # every reference-mesh vertex inside the union of a link's primitives
SETTLED_FLANGE_ERR_M = 1e-4  # after settling at the end of a 5 %-speed move
MOVING_FLANGE_ERR_M = 2e-3  # while moving at 5 % speed (lag of the damped position servo)
SETTLE_S = 0.5
COLLISION_GROUP = 3
VISUAL_GROUP = 2
HAND_TCP_Z_M = 0.1034
# Franka's published link masses (FER dynamic parameters), link0 .. link7.
PUBLISHED_LINK_MASS_KG = (0.629769, 4.970684, 0.646926, 3.228604, 3.587895, 1.225946, 1.666555, 0.735522)
PANDA_ARM_MASS_MAX_KG = 18.0  # datasheet: the arm weighs ~18 kg including its base electronics

PRIMITIVES = {int(mujoco.mjtGeom.mjGEOM_SPHERE), int(mujoco.mjtGeom.mjGEOM_CAPSULE),
              int(mujoco.mjtGeom.mjGEOM_CYLINDER), int(mujoco.mjtGeom.mjGEOM_BOX)}


def _rz(angle_rad: float) -> np.ndarray:
    c, s = np.cos(angle_rad), np.sin(angle_rad)
    T = np.eye(4)
    T[:2, :2] = [[c, -s], [s, c]]
    return T


T_FLANGE_TO_HAND_TCP = _rz(-np.pi / 4) @ np.array(
    [[1, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, HAND_TCP_Z_M], [0, 0, 0, 1]], dtype=float)


@pytest.fixture(scope="module")
def model() -> mujoco.MjModel:
    return mujoco.MjModel.from_xml_path(str(PANDA_MJCF_PATH))


@pytest.fixture(scope="module")
def reference_model() -> mujoco.MjModel:
    path = REFERENCE_DIR / "panda.xml"
    if not path.is_file():
        pytest.skip("../shared/panda_reference is absent")
    return mujoco.MjModel.from_xml_path(str(path))


def _random_configs(n: int, seed: int = 0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    return rng.uniform(PANDA.q_min_rad, PANDA.q_max_rad, size=(n, 7))


def _site_pose(m: mujoco.MjModel, d: mujoco.MjData, name: str) -> np.ndarray:
    T = np.eye(4)
    T[:3, :3] = d.site(name).xmat.reshape(3, 3)
    T[:3, 3] = d.site(name).xpos
    return T


def _rotation_angle_rad(Ra: np.ndarray, Rb: np.ndarray) -> float:
    # Chordal form: accurate near zero, where arccos((tr - 1) / 2) loses half the digits.
    return float(2 * np.arcsin(min(1.0, np.linalg.norm(Ra - Rb) / (2 * np.sqrt(2)))))


def test_mjcf_is_packaged_and_names_follow_the_contract(model):
    assert PANDA_MJCF_PATH.is_file() and PANDA_MJCF_PATH.name == "panda.xml"
    bodies = {model.body(i).name for i in range(model.nbody)}
    assert {f"link{i}" for i in range(8)} | {"flange"} <= bodies
    assert [model.joint(i).name for i in range(model.njnt)] == [f"joint{i}" for i in range(1, 8)]
    assert [model.actuator(i).name for i in range(model.nu)] == [f"actuator{i}" for i in range(1, 8)]
    flange = model.site("flange")
    assert model.body(flange.bodyid[0]).name == "flange"
    np.testing.assert_array_equal(flange.pos, 0.0)
    np.testing.assert_array_equal(flange.quat, [1, 0, 0, 0])
    # The flange is link8: 0.107 m along link7 z, no rotation.
    np.testing.assert_allclose(model.body("flange").pos, [0, 0, 0.107], atol=1e-15)
    np.testing.assert_array_equal(model.body("flange").quat, [1, 0, 0, 0])
    assert model.body("link7").id == model.body("flange").parentid[0]


def test_fk_matches_reference_link8(model, reference_model):
    d, rd = mujoco.MjData(model), mujoco.MjData(reference_model)
    ref_body = reference_model.body("panda_link8").id
    worst_pos = worst_rot = 0.0
    for q in _random_configs(N_FK_SAMPLES):
        d.qpos[:] = q
        rd.qpos[:] = q
        mujoco.mj_kinematics(model, d)
        mujoco.mj_kinematics(reference_model, rd)
        worst_pos = max(worst_pos, float(np.linalg.norm(d.site("flange").xpos - rd.xpos[ref_body])))
        worst_rot = max(worst_rot, _rotation_angle_rad(d.site("flange").xmat.reshape(3, 3),
                                                       rd.xmat[ref_body].reshape(3, 3)))
    assert worst_pos < FK_POS_TOL_M
    assert worst_rot < FK_ROT_TOL_RAD


def test_frankik_fk_is_flange_times_hand_tcp(model):
    d = mujoco.MjData(model)
    worst_pos = worst_rot = 0.0
    for q in _random_configs(N_FK_SAMPLES, seed=1):
        d.qpos[:] = q
        mujoco.mj_kinematics(model, d)
        expected = _site_pose(model, d, "flange") @ T_FLANGE_TO_HAND_TCP
        got = frankik.fk(q)
        worst_pos = max(worst_pos, float(np.linalg.norm(got[:3, 3] - expected[:3, 3])))
        worst_rot = max(worst_rot, _rotation_angle_rad(got[:3, :3], expected[:3, :3]))
    assert worst_pos < FK_POS_TOL_M
    assert worst_rot < FK_ROT_TOL_RAD
    # frankik's own constant is the same transform, rounded to 3 digits: close, but not exact.
    rounded = frankik.FrankaKinematics.FrankaHandTCPOffset
    np.testing.assert_allclose(rounded, T_FLANGE_TO_HAND_TCP, atol=1e-3)
    assert np.abs(rounded - T_FLANGE_TO_HAND_TCP).max() > 1e-5


def test_joint_and_actuator_limits_equal_the_panda_profile(model):
    np.testing.assert_allclose(model.jnt_range[:, 0], PANDA.q_min_rad, rtol=0, atol=LIMIT_TOL_RAD)
    np.testing.assert_allclose(model.jnt_range[:, 1], PANDA.q_max_rad, rtol=0, atol=LIMIT_TOL_RAD)
    assert model.jnt_limited.all()
    np.testing.assert_allclose(model.actuator_ctrlrange, model.jnt_range, rtol=0, atol=LIMIT_TOL_RAD)
    np.testing.assert_allclose(model.actuator_forcerange[:, 1], PANDA.tau_max_nm)
    np.testing.assert_allclose(model.actuator_forcerange[:, 0], -np.array(PANDA.tau_max_nm))
    assert model.actuator_forcelimited.all() and model.actuator_ctrllimited.all()
    assert [model.joint(model.actuator_trnid[i, 0]).name for i in range(7)] == [f"joint{i}" for i in range(1, 8)]


def test_profiles_agree_with_frankik():
    np.testing.assert_array_equal(PANDA.q_min_rad, frankik.q_min_panda)
    np.testing.assert_array_equal(PANDA.q_max_rad, frankik.q_max_panda)
    # frankik's FR3 box is a conservative subset of the FR3 datasheet range.
    assert FR3.contains(frankik.q_min_fr3) and FR3.contains(frankik.q_max_fr3)
    assert any(lo < fl for lo, fl in zip(FR3.q_min_rad, frankik.q_min_fr3))


def test_masses_are_the_published_values(model):
    masses = [float(model.body(f"link{i}").mass[0]) for i in range(8)]
    np.testing.assert_allclose(masses, PUBLISHED_LINK_MASS_KG, rtol=0, atol=MASS_TOL_KG)
    assert sum(masses) < PANDA_ARM_MASS_MAX_KG
    assert model.body("flange").mass[0] == 0.0  # a pure frame: tools bring their own mass
    # Gravity compensation on every moving link (the real arm compensates its own weight).
    assert all(model.body_gravcomp[model.body(f"link{i}").id] == 1.0 for i in range(1, 8))


def test_inertias_match_the_reference(model, reference_model):
    for i in range(8):
        ours, ref = model.body(f"link{i}"), reference_model.body(f"panda_link{i}")
        np.testing.assert_allclose(ours.mass, ref.mass, atol=MASS_TOL_KG)
        np.testing.assert_allclose(ours.ipos, ref.ipos, atol=INERTIA_TOL)
        np.testing.assert_allclose(np.sort(ours.inertia), np.sort(ref.inertia), atol=INERTIA_TOL)


def test_home_configuration_is_inside_the_limits():
    assert PANDA.contains(HOME_Q_RAD, margin_rad=0.05)
    assert FR3.contains(HOME_Q_RAD)


def test_profile_lookup_and_limit_checks():
    assert get_profile("panda") is PANDA and get_profile("fr3") is FR3
    assert set(PROFILES) == {"panda", "fr3"}
    with pytest.raises(ValueError, match="valid choices: fr3, panda"):
        get_profile("ur5")
    q = list(HOME_Q_RAD)
    assert PANDA.violated_joints(q) == ()
    q[3] = PANDA.q_max_rad[3] + 1e-3  # joint4 just past its upper limit
    q[5] = float("nan")
    assert PANDA.violated_joints(q) == (3, 5)
    assert not PANDA.contains(q)
    at_limit = list(PANDA.q_min_rad)
    assert PANDA.contains(at_limit) and not PANDA.contains(at_limit, margin_rad=1e-3)
    with pytest.raises(ValueError):
        PANDA.contains(q[:6])


def test_every_link_has_named_primitive_collision_geoms(model):
    for i in range(model.ngeom):
        assert model.geom(i).name, f"geom {i} has no name"
    for link in range(8):
        body_id = model.body(f"link{link}").id
        geoms = [model.geom(i) for i in range(model.ngeom) if model.geom_bodyid[i] == body_id]
        collision = [g for g in geoms if g.name.startswith(f"link{link}_c")]
        visual = [g for g in geoms if g.name.startswith(f"link{link}_v")]
        assert collision, f"link{link} has no collision geoms"
        assert visual, f"link{link} has no visual geoms"
        for g in collision:
            assert int(g.type[0]) in PRIMITIVES
            assert g.group[0] == COLLISION_GROUP and g.contype[0] and g.conaffinity[0]
        for g in visual:
            assert g.group[0] == VISUAL_GROUP and g.contype[0] == 0 and g.conaffinity[0] == 0


def _load_obj_vertices(path: Path) -> np.ndarray:
    with path.open() as fh:
        return np.array([[float(v) for v in line.split()[1:4]] for line in fh if line.startswith("v ")])


def _primitive_sdf(m: mujoco.MjModel, geom_id: int, x_body: np.ndarray) -> np.ndarray:
    """Signed distance (m) of body-frame points to one primitive geom."""
    R = np.empty(9)
    mujoco.mju_quat2Mat(R, m.geom_quat[geom_id])
    x = (x_body - m.geom_pos[geom_id]) @ R.reshape(3, 3)  # into the geom frame
    size = m.geom_size[geom_id]
    kind = m.geom_type[geom_id]
    if kind == mujoco.mjtGeom.mjGEOM_SPHERE:
        return np.linalg.norm(x, axis=1) - size[0]
    if kind == mujoco.mjtGeom.mjGEOM_CAPSULE:
        z = np.clip(x[:, 2], -size[1], size[1])
        return np.linalg.norm(x - np.c_[np.zeros((len(x), 2)), z], axis=1) - size[0]
    if kind == mujoco.mjtGeom.mjGEOM_CYLINDER:
        d = np.c_[np.hypot(x[:, 0], x[:, 1]) - size[0], np.abs(x[:, 2]) - size[1]]
        return np.minimum(d.max(axis=1), 0) + np.linalg.norm(np.maximum(d, 0), axis=1)
    q = np.abs(x) - size  # box
    return np.linalg.norm(np.maximum(q, 0), axis=1) + np.minimum(q.max(axis=1), 0)


@pytest.mark.parametrize("link", range(8))
def test_reference_mesh_is_inside_the_collision_primitives(model, link):
    mesh = REFERENCE_DIR / f"link{link}.obj"
    if not mesh.is_file():
        pytest.skip("../shared/panda_reference is absent")
    vertices = _load_obj_vertices(mesh)  # in the link frame, same as our bodies
    body_id = model.body(f"link{link}").id
    ids = [i for i in range(model.ngeom)
           if model.geom_bodyid[i] == body_id and model.geom(i).name.startswith(f"link{link}_c")]
    outside = np.min([_primitive_sdf(model, i, vertices) for i in ids], axis=0)
    assert outside.max() < CONTAINMENT_TOL_M


def test_position_servos_track_a_slow_move_and_settle(model):
    d, dk = mujoco.MjData(model), mujoco.MjData(model)
    q0 = np.array(HOME_Q_RAD)
    q1 = q0 + np.array([-0.30, 0.25, -0.20, 0.35, 0.30, -0.25, 0.40])
    dq_max = 0.05 * np.array(PANDA.dq_max_rad_s)
    ddq_max = 0.05 * np.array(PANDA.ddq_max_rad_s2)
    span = np.abs(q1 - q0)
    # Quintic time scaling: peak velocity 1.875 span/T, peak acceleration 5.774 span/T^2.
    duration_s = max(np.max(1.875 * span / dq_max), np.max(np.sqrt(5.774 * span / ddq_max)))
    d.qpos[:] = d.ctrl[:] = q0
    mujoco.mj_forward(model, d)
    worst_moving = 0.0
    n_steps = int((duration_s + SETTLE_S) / model.opt.timestep)
    for k in range(1, n_steps + 1):
        s = min(1.0, k * model.opt.timestep / duration_s)
        d.ctrl[:] = q0 + (q1 - q0) * (10 * s**3 - 15 * s**4 + 6 * s**5)
        mujoco.mj_step(model, d)
        dk.qpos[:] = d.ctrl
        mujoco.mj_kinematics(model, dk)
        err = float(np.linalg.norm(d.site("flange").xpos - dk.site("flange").xpos))
        worst_moving = max(worst_moving, err)
    assert worst_moving < MOVING_FLANGE_ERR_M
    assert err < SETTLED_FLANGE_ERR_M
    assert np.all(np.abs(d.actuator_force) <= np.array(PANDA.tau_max_nm))


def test_dm_control_attaches_a_tool_at_the_flange_site():
    os.environ.setdefault("MUJOCO_GL", "egl")  # dm_control imports glfw, which warns when headless
    from dm_control import mjcf

    panda = mjcf.from_path(str(PANDA_MJCF_PATH))
    tool = mjcf.RootElement(model="bracket")
    plate = tool.worldbody.add("body", name="plate", pos=[0.01, -0.02, 0.03])
    plate.add("geom", name="plate", type="box", size=[0.039, 0.025, 0.005], mass=0.1)
    plate.add("site", name="tip")
    panda.find("site", "flange").attach(tool)
    world = mjcf.RootElement(model="cell")
    world.attach(panda)
    physics = mjcf.Physics.from_mjcf_model(world)
    m, d = physics.model.ptr, physics.data.ptr
    assert m.nu == 7 and m.nq == 7
    d.qpos[:] = HOME_Q_RAD
    mujoco.mj_kinematics(m, d)
    T_flange = _site_pose(m, d, "panda/flange")
    tip = d.site("panda/bracket/tip").xpos
    np.testing.assert_allclose(tip, T_flange[:3, :3] @ [0.01, -0.02, 0.03] + T_flange[:3, 3], atol=1e-12)
    flange_body = m.body("panda/flange").id
    tool_body = m.body("panda/bracket/plate").id
    ancestors = set()
    b = tool_body
    while b:
        b = m.body_parentid[b]
        ancestors.add(b)
    assert flange_body in ancestors
