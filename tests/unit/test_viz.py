"""RerunRecorder: record a tiny synthetic run into run.rrd and read it back with rerun's reader.

The model is a small MJCF with every drawable geom type, "/" in names and a 3-joint chain, so
the tests pin the entity layout, the geometry parameters and - by composing the logged transforms
along each entity path - that the recording puts every geom where MuJoCo has it.
"""

from __future__ import annotations

import shutil
import socket
import subprocess
import sys
from collections import defaultdict
from pathlib import Path

import mujoco
import numpy as np
import pyarrow as pa
import pytest
from rerun.chunk import RrdReader

from raptar_twin.campaign.viz import STATUS_RGB, RerunRecorder, power_color, sanitize
from raptar_twin.errors import RaptarError
from raptar_twin.motion.ik import IKResult
from raptar_twin.motion.point_motion import PointMotion
from raptar_twin.records import PointRecord
from raptar_twin.scenario.grid import ScanPoint

# rerun stores transforms and positions as float32.
POS_TOL_M = 1e-5
ROT_TOL = 1e-5
TIME_TOL_S = 1e-9
DT_S = 0.002  # physics step of the synthetic "twin"

MJCF = """
<mujoco model="viz_test">
  <asset>
    <mesh name="tetra" vertex="0 0 0  0.03 0 0  0 0.03 0  0 0 0.03"/>
    <material name="red" rgba="0.9 0.1 0.1 1"/>
  </asset>
  <worldbody>
    <geom name="floor" type="plane" size="0 0 0.1" rgba="0.3 0.3 0.3 1"/>
    <body name="table/" pos="0.6 0.2 0.01">
      <geom name="table/top" type="box" size="0.5 0.5 0.01" material="red"/>
    </body>
    <body name="panda/link1" pos="0 0 0.333">
      <joint name="j1" type="hinge" axis="0 0 1"/>
      <geom name="panda/cap1" type="capsule" size="0.06 0.1" pos="0 0 -0.05" quat="1 0.2 0 0"/>
      <body name="panda/link2" pos="0.1 0 0.05" quat="0.7071068 -0.7071068 0 0">
        <joint name="j2" type="hinge" axis="0 0 1"/>
        <geom name="panda/cyl2" type="cylinder" size="0.05 0.08" pos="0 -0.1 0"/>
        <geom name="panda/sph2" type="sphere" size="0.03" pos="0 -0.2 0.02"/>
        <geom name="panda/ell2" type="ellipsoid" size="0.02 0.03 0.04" pos="0.05 -0.2 0"/>
        <body name="panda/link3" pos="0 -0.316 0" quat="0.7071068 0.7071068 0 0">
          <joint name="j3" type="hinge" axis="0 0 1"/>
          <geom name="panda/mesh3" type="mesh" mesh="tetra" pos="0.01 0.02 0.03"
                quat="0.9238795 0 0.3826834 0"/>
          <site name="horn/aperture" pos="0 0 0.1"/>
        </body>
      </body>
    </body>
  </worldbody>
</mujoco>
"""

LINK1 = "world/panda_link1"
LINK2 = f"{LINK1}/panda_link2"
LINK3 = f"{LINK2}/panda_link3"


@pytest.fixture(scope="module")
def model() -> mujoco.MjModel:
    return mujoco.MjModel.from_xml_string(MJCF)


def _q(k: int) -> np.ndarray:
    return np.array([0.4, -0.7, 1.1]) * np.sin(0.01 * k + np.array([0.0, 1.0, 2.0]))


def _record(index: int, status: str, *, power_dbm: float | None = None,
            lab_time_s: float, position=None) -> PointRecord:
    return PointRecord(index=index, phi_deg=10.0 * index, theta_deg=30.0, radius_m=0.05,
                       status=status, power_dbm=power_dbm, valid=status == "measured",
                       reason=None if status == "measured" else f"{status} for the test",
                       lab_time_s=lab_time_s, probe_position_true_m=position)


def _unreachable_motion(index: int, target_m) -> PointMotion:
    T = np.eye(4)
    T[:3, 3] = target_m
    return PointMotion(point=ScanPoint(index, 10.0 * index, 30.0, 0.05), T_world_probe=T,
                       ik=IKResult((), (), 0, 0.0, "no IK solution"), plan=None,
                       trajectory=None, reason="no IK solution")


def _read(path: Path) -> dict[str, list[tuple[bool, pa.RecordBatch]]]:
    """entity path (no leading "/") -> [(is_static, record batch), ...]."""
    out: dict[str, list[tuple[bool, pa.RecordBatch]]] = defaultdict(list)
    for chunk in RrdReader(path).stream().to_chunks():
        out[chunk.entity_path.lstrip("/")].append((chunk.is_static, chunk.to_record_batch()))
    return out


def _static(store, entity: str, column: str):
    rows = [rb.column(column).to_pylist() for static, rb in store[entity]
            if static and column in rb.schema.names]
    assert len(rows) == 1, f"{entity}:{column} logged {len(rows)} times statically"
    (values,) = rows[0]
    return values


def _temporal(store, entity: str, column: str, timeline: str = "sim_time"):
    """(times_s, values) of a temporal column, sorted by time."""
    times, values = [], []
    for static, rb in store[entity]:
        if static or column not in rb.schema.names:
            continue
        times += [ns * 1e-9 for ns in rb.column(timeline).cast(pa.int64()).to_pylist()]
        values += rb.column(column).to_pylist()
    order = np.argsort(times, kind="stable")
    return np.array(times)[order], [values[i] for i in order]


def _quat_matrix(xyzw) -> np.ndarray:
    x, y, z, w = xyzw
    out = np.empty(9)
    mujoco.mju_quat2Mat(out, np.array([w, x, y, z], dtype=float))
    return out.reshape(3, 3)


def _pose(translation, xyzw) -> np.ndarray:
    T = np.eye(4)
    T[:3, :3] = _quat_matrix(xyzw)
    T[:3, 3] = translation
    return T


def _world_pose(store, entity: str, t_s: float) -> np.ndarray:
    """Compose the transforms logged along ``entity``'s path as rerun does at time ``t_s``
    (static ones, else the latest at or before ``t_s``)."""
    T = np.eye(4)
    parts = entity.split("/")
    for depth in range(1, len(parts) + 1):
        path = "/".join(parts[:depth])
        if path not in store:
            continue
        static = [rb for s, rb in store[path] if s and "Transform3D:translation" in rb.schema.names]
        if static:
            (tr,), (q,) = (static[0].column(c).to_pylist()[0] for c in
                           ("Transform3D:translation", "Transform3D:quaternion"))
        else:
            times, trs = _temporal(store, path, "Transform3D:translation")
            _, qs = _temporal(store, path, "Transform3D:quaternion")
            if len(times) == 0:
                continue
            k = int(np.searchsorted(times, t_s + TIME_TOL_S, side="right")) - 1
            assert k >= 0, f"{path}: no transform at or before t = {t_s}"
            (tr,), (q,) = trs[k], qs[k]
        T = T @ _pose(tr, q)
    return T


@pytest.fixture(scope="module")
def run(model, tmp_path_factory):
    """A synthetic run: 0.2 s of physics-rate states through the decimating callback, then
    two measured points and one unreachable point; returns (rrd path, facts to check)."""
    rrd = tmp_path_factory.mktemp("run") / "run.rrd"
    reference = {0: -30.0, 1: -40.0}
    data = mujoco.MjData(model)
    with RerunRecorder(model, rrd, reference=reference) as rec:
        callback = rec.state_callback(decimation_s=0.05)
        for k in range(101):  # t = 0 .. 0.2 s at 2 ms -> logged at 0, 0.05, 0.1, 0.15, 0.2
            data.qpos[:] = _q(k)
            callback(k * DT_S, data)
        mujoco.mj_kinematics(model, data)
        p0 = data.site_xpos[0].copy()
        rec.on_point(_record(0, "measured", power_dbm=-31.5, lab_time_s=0.2,
                             position=p0), None)
        p1 = p0 + [0.01, 0.0, 0.0]
        rec.on_point(_record(1, "measured", power_dbm=-38.0, lab_time_s=0.3,
                             position=p1), None)
        target = [0.4, 0.1, 0.2]
        rec.on_point(_record(2, "unreachable", lab_time_s=0.35), _unreachable_motion(2, target))
    return rrd, {"p0": p0, "p1": p1, "target": target, "q_last": _q(100)}


def test_recording_file_is_written_and_non_trivial(run):
    rrd, _ = run
    assert rrd.is_file()
    assert rrd.stat().st_size > 2_000  # holds geometry, not just a header


def test_rerun_verifies_the_recording(run):
    """rerun's own verifier decodes every archetype in the file (catches malformed batches)."""
    rrd, _ = run
    exe = shutil.which("rerun") or str(Path(sys.executable).parent / "rerun")
    result = subprocess.run([exe, "rrd", "verify", str(rrd)], capture_output=True, text=True,
                            timeout=60)
    assert result.returncode == 0, result.stderr
    assert "verified without error" in result.stderr + result.stdout


def test_static_geometry_once_per_geom_under_the_body_tree(run, model):
    rrd, _ = run
    store = _read(rrd)
    expected = {
        "world/geoms/floor", "world/table/geoms/table_top", f"{LINK1}/geoms/panda_cap1",
        f"{LINK2}/geoms/panda_cyl2", f"{LINK2}/geoms/panda_sph2", f"{LINK2}/geoms/panda_ell2",
        f"{LINK3}/geoms/panda_mesh3"}
    assert {p for p in store if "/geoms/" in p} == expected
    assert len(expected) == model.ngeom
    for path in expected:  # logged once, static only
        assert all(static for static, _ in store[path]), path

    assert _static(store, f"{LINK1}/geoms/panda_cap1", "Capsules3D:lengths") == [
        pytest.approx(0.2)]
    assert _static(store, f"{LINK1}/geoms/panda_cap1", "Capsules3D:radii") == [
        pytest.approx(0.06)]
    # MuJoCo capsules are centred; rerun's start at the origin and extend along +z.
    assert np.allclose(_static(store, f"{LINK1}/geoms/panda_cap1", "Capsules3D:translations"),
                       [[0.0, 0.0, -0.1]])
    assert _static(store, f"{LINK2}/geoms/panda_cyl2", "Cylinders3D:lengths") == [
        pytest.approx(0.16)]
    assert np.allclose(_static(store, f"{LINK2}/geoms/panda_cyl2", "Cylinders3D:centers"),
                       [[0.0, 0.0, 0.0]])
    assert np.allclose(_static(store, f"{LINK2}/geoms/panda_ell2", "Ellipsoids3D:half_sizes"),
                       [[0.02, 0.03, 0.04]])
    assert np.allclose(_static(store, f"{LINK2}/geoms/panda_sph2", "Ellipsoids3D:half_sizes"),
                       [[0.03, 0.03, 0.03]])
    assert np.allclose(_static(store, "world/table/geoms/table_top", "Boxes3D:half_sizes"),
                       [[0.5, 0.5, 0.01]])
    # Material colour applies when the geom keeps MuJoCo's default rgba (0.9,0.1,0.1 -> 230,26,26).
    color = _static(store, "world/table/geoms/table_top", "Boxes3D:colors")[0]
    assert color >> 24 == 230 and (color >> 16) & 0xFF == 26
    mesh_id = model.geom_dataid[model.geom("panda/mesh3").id]
    vertices = _static(store, f"{LINK3}/geoms/panda_mesh3", "Mesh3D:vertex_positions")
    faces = _static(store, f"{LINK3}/geoms/panda_mesh3", "Mesh3D:triangle_indices")
    assert len(vertices) == model.mesh_vertnum[mesh_id] == 4
    assert len(faces) == model.mesh_facenum[mesh_id] == 4
    assert np.allclose(vertices, model.mesh_vert[model.mesh_vertadr[mesh_id]:][:4], atol=1e-6)
    assert len(_static(store, f"{LINK3}/geoms/panda_mesh3", "Mesh3D:vertex_normals")) == 4
    # The site frame (probe aperture) is drawn as axes.
    assert "TransformAxes3D:axis_length" in store[f"{LINK3}/sites/horn_aperture"][0][1].schema.names


def test_moving_bodies_are_decimated_on_sim_time_and_static_bodies_are_static(run):
    rrd, _ = run
    store = _read(rrd)
    for link in (LINK1, LINK2, LINK3):
        times, translations = _temporal(store, link, "Transform3D:translation")
        assert np.allclose(times, [0.0, 0.05, 0.1, 0.15, 0.2], atol=TIME_TOL_S), link
        assert not any(static for static, _ in store[link])
    # The table body has no joint: one static transform, nothing on the timeline.
    assert _static(store, "world/table", "Transform3D:translation") == [
        pytest.approx([0.6, 0.2, 0.01])]
    assert all(static for static, _ in store["world/table"])


def test_logged_transforms_put_every_geom_where_mujoco_has_it(run, model):
    rrd, facts = run
    store = _read(rrd)
    data = mujoco.MjData(model)
    for k, t_s in ((0, 0.0), (50, 0.1), (100, 0.2)):
        data.qpos[:] = _q(k)
        mujoco.mj_kinematics(model, data)
        for g in range(model.ngeom):
            body = model.body(model.geom_bodyid[g]).name
            prefix = {"world": "world", "table/": "world/table", "panda/link1": LINK1,
                      "panda/link2": LINK2, "panda/link3": LINK3}[body]
            entity = f"{prefix}/geoms/{sanitize(model.geom(g).name)}"
            T = _world_pose(store, entity, t_s)
            assert np.allclose(T[:3, 3], data.geom_xpos[g], atol=POS_TOL_M), (entity, t_s)
            assert np.allclose(T[:3, :3], data.geom_xmat[g].reshape(3, 3), atol=ROT_TOL), entity
    # Between two logged states the viewer holds the earlier one (latest-at).
    assert np.allclose(_world_pose(store, f"{LINK3}/sites/horn_aperture", 0.199)[:3, 3],
                       _world_pose(store, f"{LINK3}/sites/horn_aperture", 0.15)[:3, 3])
    assert np.allclose(_world_pose(store, f"{LINK3}/sites/horn_aperture", 0.2)[:3, 3],
                       facts["p0"], atol=POS_TOL_M)


def test_p_rx_and_error_scalars_one_row_per_measured_point(run):
    rrd, _ = run
    store = _read(rrd)
    times, values = _temporal(store, "plots/p_rx_dbm", "Scalars:scalars")
    assert np.allclose(times, [0.2, 0.3])
    assert values == [[-31.5], [-38.0]]
    times, values = _temporal(store, "plots/error_db", "Scalars:scalars")
    assert np.allclose(times, [0.2, 0.3])
    assert np.allclose(values, [[-1.5], [2.0]])
    _, values = _temporal(store, "plots/p_rx_dbm", "Scalars:scalars", timeline="point")
    assert len(values) == 2


def test_probe_path_points_and_text_log(run):
    rrd, facts = run
    store = _read(rrd)
    times, strips = _temporal(store, "world/probe_path", "LineStrips3D:strips")
    assert np.allclose(times, [0.2, 0.3])  # unreachable point: no true position, no new path
    assert np.allclose(strips[-1][0], [facts["p0"], facts["p1"]], atol=POS_TOL_M)

    times, positions = _temporal(store, "world/scan/points", "Points3D:positions")
    _, colors = _temporal(store, "world/scan/points", "Points3D:colors")
    assert np.allclose(times, [0.2, 0.3, 0.35])
    assert np.allclose(positions[-1], [facts["p0"], facts["p1"], facts["target"]], atol=POS_TOL_M)

    def rgb(packed: int) -> tuple[int, int, int]:
        return packed >> 24, (packed >> 16) & 0xFF, (packed >> 8) & 0xFF

    assert [rgb(c) for c in colors[-1]] == [power_color(-31.5), power_color(-38.0),
                                            STATUS_RGB["unreachable"]]
    _, lines = _temporal(store, "log", "TextLog:text")
    assert len(lines) == 3
    assert "P_rx -31.50 dBm" in lines[0][0] and "error -1.50 dB" in lines[0][0]
    assert "unreachable" in lines[2][0]
    _, levels = _temporal(store, "log", "TextLog:level")
    assert [lv[0] for lv in levels] == ["INFO", "INFO", "WARN"]


def test_power_colormap_is_fixed_and_clipped():
    assert power_color(-70.0) == (68, 1, 84)
    assert power_color(-20.0) == (253, 231, 37)
    assert power_color(-200.0) == power_color(-70.0)
    assert power_color(0.0) == power_color(-20.0)
    assert power_color(-45.0) == (33, 145, 140)  # mid-scale anchor
    assert power_color(-30.0, (-40.0, -20.0)) == power_color(-45.0)


def test_invalid_point_gets_status_colour_and_no_p_rx_sample(model, tmp_path):
    rrd = tmp_path / "run.rrd"
    with RerunRecorder(model, rrd) as rec:
        rec.on_point(_record(0, "invalid", power_dbm=-95.0, lab_time_s=1.0,
                             position=(0.1, 0.2, 0.3)), None)
    store = _read(rrd)
    _, colors = _temporal(store, "world/scan/points", "Points3D:colors")
    assert colors[-1][0] >> 8 == (255 << 16) | (140 << 8) | 0  # orange
    assert _temporal(store, "plots/p_rx_dbm", "Scalars:scalars")[1] == []
    _, lines = _temporal(store, "log", "TextLog:text")
    assert "P_rx -95.00 dBm" in lines[0][0] and "invalid" in lines[0][0]


def _state_times(rrd: Path) -> np.ndarray:
    return _temporal(_read(rrd), LINK1, "Transform3D:translation")[0]


def test_end_pose_between_ticks_is_logged_at_its_own_time(model, tmp_path):
    """The twin stops a motion between two 50 ms ticks: its end pose must still be recorded."""
    rrd = tmp_path / "run.rrd"
    data = mujoco.MjData(model)
    with RerunRecorder(model, rrd) as rec:
        callback = rec.state_callback(decimation_s=0.05)
        for k in range(40):  # 0 .. 0.078 s: ticks at 0 and 0.05, motion ends at 0.078
            data.qpos[:] = _q(k)
            callback(k * DT_S, data)
        rec.on_point(_record(0, "measured", power_dbm=-30.0, lab_time_s=20.0,
                             position=(0.0, 0.0, 0.0)), None)
    assert np.allclose(_state_times(rrd), [0.0, 0.05, 0.078], atol=TIME_TOL_S)
    data.qpos[:] = _q(39)
    mujoco.mj_kinematics(model, data)
    g = model.geom("panda/mesh3").id
    T = _world_pose(_read(rrd), f"{LINK3}/geoms/panda_mesh3", 20.0)  # held through the dwell
    assert np.allclose(T[:3, 3], data.geom_xpos[g], atol=POS_TOL_M)


def test_force_and_time_running_backwards(model, tmp_path):
    data = mujoco.MjData(model)
    rrd = tmp_path / "force.rrd"
    with RerunRecorder(model, rrd) as rec:
        callback = rec.state_callback(decimation_s=0.05)
        callback(0.0, data)
        callback(0.01, data)  # skipped, pending ...
        callback(0.015, data, force=True)  # ... superseded: no gap, the arm kept moving
        callback(0.02, data)  # skipped, pending ...
        callback(0.5, data)  # ... logged: the motion ended at 0.02, the clock moved on
    assert np.allclose(_state_times(rrd), [0.0, 0.015, 0.02, 0.5])
    rrd = tmp_path / "backwards.rrd"
    with RerunRecorder(model, rrd) as rec:
        callback = rec.state_callback(decimation_s=0.05)
        callback(1.0, data)
        callback(1.01, data)  # pending on the old timeline ...
        callback(0.5, data)  # ... dropped: the twin was re-initialized
    assert np.allclose(_state_times(rrd), [0.5, 1.0])


def test_joint_positions_alone_give_the_same_poses(model, tmp_path):
    """Hardware runs log measured joint angles (no MjData): same result as a full state."""
    rrd = tmp_path / "run.rrd"
    qpos_adr = [model.jnt_qposadr[model.joint(name).id] for name in ("j1", "j2", "j3")]
    q = _q(37)
    with RerunRecorder(model, rrd) as rec:
        rec.log_joint_positions(1.5, q, qpos_adr)
        with pytest.raises(ValueError, match="addresses"):
            rec.log_joint_positions(1.6, q[:2], qpos_adr)
    data = mujoco.MjData(model)
    data.qpos[qpos_adr] = q
    mujoco.mj_kinematics(model, data)
    g = model.geom("panda/mesh3").id
    T = _world_pose(_read(rrd), f"{LINK3}/geoms/panda_mesh3", 1.5)
    assert np.allclose(T[:3, 3], data.geom_xpos[g], atol=POS_TOL_M)
    assert np.allclose(T[:3, :3], data.geom_xmat[g].reshape(3, 3), atol=ROT_TOL)


def test_mocap_bodies_are_moving_bodies(tmp_path):
    """A mocap body (e.g. a target marker) moves without joints: it is on the timeline too,
    also through the callback's held-back end state."""
    model = mujoco.MjModel.from_xml_string(
        "<mujoco><worldbody><body name='target' mocap='true'>"
        "<geom name='marker' type='box' size='0.01 0.01 0.01'/></body></worldbody></mujoco>")
    data = mujoco.MjData(model)
    rrd = tmp_path / "run.rrd"
    with RerunRecorder(model, rrd) as rec:
        callback = rec.state_callback(decimation_s=0.05)
        data.mocap_pos[0] = (0.1, 0.2, 0.3)
        callback(0.0, data)
        data.mocap_pos[0] = (0.4, 0.5, 0.6)
        callback(0.01, data)  # held back, logged at close
    store = _read(rrd)
    assert np.allclose(_temporal(store, "world/target", "Transform3D:translation")[0],
                       [0.0, 0.01])
    assert np.allclose(_world_pose(store, "world/target/geoms/marker", 0.005)[:3, 3],
                       (0.1, 0.2, 0.3), atol=POS_TOL_M)
    assert np.allclose(_world_pose(store, "world/target/geoms/marker", 0.01)[:3, 3],
                       (0.4, 0.5, 0.6), atol=POS_TOL_M)


def test_state_from_another_model_is_refused(model, tmp_path):
    other = mujoco.MjModel.from_xml_string(
        "<mujoco><worldbody><body><joint type='hinge'/><geom size='0.1'/></body></worldbody>"
        "</mujoco>")
    with RerunRecorder(model, tmp_path / "run.rrd") as rec:
        with pytest.raises(ValueError, match="qpos"):
            rec.log_state(0.0, mujoco.MjData(other))


def test_closed_recorder_refuses_more_data_and_close_is_idempotent(model, tmp_path):
    rec = RerunRecorder(model, tmp_path / "run.rrd")
    rec.close()
    rec.close()
    with pytest.raises(RaptarError, match="closed"):
        rec.on_point(_record(0, "measured", power_dbm=-30.0, lab_time_s=0.0,
                             position=(0, 0, 0)), None)
    assert "world/geoms/floor" in _read(tmp_path / "run.rrd")


def test_needs_a_file_or_a_viewer(model):
    with pytest.raises(RaptarError, match="--view"):
        RerunRecorder(model, None)


def _free_port() -> int:
    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        return sock.getsockname()[1]


def test_viewer_without_display_fails_with_one_line_error(model, tmp_path, monkeypatch):
    for name in ("DISPLAY", "WAYLAND_DISPLAY", "WAYLAND_SOCKET"):
        monkeypatch.delenv(name, raising=False)
    rrd = tmp_path / "run.rrd"
    with pytest.raises(RaptarError) as info:
        RerunRecorder(model, rrd, spawn_viewer=True, viewer_port=_free_port())
    message = str(info.value)
    assert "\n" not in message and "viewer" in message and "display" in message
    assert not rrd.exists()  # failed before anything was written


def test_nominal_scene_geoms_all_recorded(tmp_path):
    from raptar_twin.cell import scene as scene_mod
    from raptar_twin.scenario.rig_spec import RigSpec

    scene = scene_mod.nominal_scene(RigSpec())
    rrd = tmp_path / "run.rrd"
    with RerunRecorder(scene.model, rrd) as rec:
        data = mujoco.MjData(scene.model)
        rec.log_state(0.0, data)
        geom_paths = dict(rec.geom_paths)
        skipped = list(rec.skipped_geoms)
    store = _read(rrd)
    assert len(geom_paths) + len(skipped) == scene.model.ngeom
    assert set(geom_paths.values()) <= set(store)
    # The body tree as the scene names it: attachment "panda/" -> "panda", links below it.
    link7 = "world/panda/panda_link0/panda_link1/panda_link2/panda_link3/panda_link4/" \
            "panda_link5/panda_link6/panda_link7"
    assert link7 in store and not any(static for static, _ in store[link7])
    horn = scene.model.geom("panda/horn/flare").id
    assert geom_paths[horn].startswith(f"{link7}/panda_flange/panda_horn/geoms/")
    # The probe aperture frame lands where MuJoCo has it (home pose, i.e. moved joints).
    home_q = (0.15, -0.16, 0.22, -2.41, 0.10, 2.25, 0.6)
    data.qpos[scene.qpos_adr] = home_q
    rrd_home = tmp_path / "home.rrd"
    with RerunRecorder(scene.model, rrd_home) as rec:
        rec.log_state(3.0, data)
    store = _read(rrd_home)
    site = sanitize(scene.model.site(scene.probe_site).name)
    site_entity = next(p for p in store if p.endswith(f"/sites/{site}"))
    mujoco.mj_kinematics(scene.model, data)
    T = _world_pose(store, site_entity, 3.0)
    assert np.allclose(T[:3, 3], data.site_xpos[scene.probe_site], atol=POS_TOL_M)
    assert np.allclose(T[:3, :3], data.site_xmat[scene.probe_site].reshape(3, 3), atol=ROT_TOL)
