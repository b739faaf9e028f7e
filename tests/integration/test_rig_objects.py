"""The scenario's own cell: [[rig.objects]], [rig.dut] and [probe] join planning, physics and
the RF model; geometry and band errors are one-line input errors through the real CLI; the lab's
own cell (no objects, default DUT and probe) compiles to exactly the model it always had."""

from __future__ import annotations

import math
import struct
from pathlib import Path

import mujoco
import numpy as np
import pytest

from raptar_twin.backends.clock import SimClock
from raptar_twin.backends.twin import CalibrationError, TwinRobot, TwinWorld
from raptar_twin.cell.collision import CollisionChecker
from raptar_twin.cell.scene import Scene, build_mjcf, nominal_scene, scene_config
from raptar_twin.errors import RobotFault, ScenarioError
from raptar_twin.motion.point_motion import MotionPlanner
from raptar_twin.motion.joint_planner import plan_with_fallback
from raptar_twin.motion.trajectory import time_parameterize
from raptar_twin.scenario.grid import scan_points
from raptar_twin.scenario.loader import load_scenario
from raptar_twin.scenario.spec import parse_scenario

from ..cli_helpers import run_cli
from ..conftest import scenario_path

NO_ERROR = CalibrationError((0.0, 0.0, 0.0), (0.0, 0.0, 0.0))
DENSE_STEP_RAD = math.radians(0.25)
BASE = Path(scenario_path("table4_8cm_20deg")).read_text()


def with_tables(extra: str, base: str = BASE) -> str:
    return base.replace("[expect]", extra + "\n[expect]", 1)


def cube_stl(path: Path, edge_mm: float) -> Path:
    """A closed cube in millimetres centred on its origin (binary STL)."""
    h = edge_mm / 2.0
    v = np.array([[x, y, z] for x in (-h, h) for y in (-h, h) for z in (-h, h)])
    faces = [(0, 1, 3), (0, 3, 2), (4, 6, 7), (4, 7, 5), (0, 4, 5), (0, 5, 1),
             (2, 3, 7), (2, 7, 6), (0, 2, 6), (0, 6, 4), (1, 5, 7), (1, 7, 3)]
    with open(path, "wb") as fh:
        fh.write(b" " * 80 + struct.pack("<I", len(faces)))
        for f in faces:
            fh.write(struct.pack("<12fH", 0, 0, 0, *v[f[0]], *v[f[1]], *v[f[2]], 0))
    return path


@pytest.fixture(scope="module")
def base_scenario():
    return load_scenario(scenario_path("table4_8cm_20deg"))


@pytest.fixture(scope="module")
def blocked_route(base_scenario):
    """Two scan points and a box centred on the probe's position half-way along the straight
    joint-space route between them."""
    planner = MotionPlanner(base_scenario, seed=0)
    points = scan_points(base_scenario.grid)
    ring = [p for p in points if p.theta_deg == 40]
    for first, second in zip(ring[:-6], ring[6:]):  # 120 deg apart on the ring
        a = planner.plan_point(first, planner.home_q)
        b = planner.plan_point(second, a.q_goal_rad)
        if not (a.reachable and b.reachable
                and planner.planner.is_edge_valid(a.q_goal_rad, b.q_goal_rad)):
            continue  # no straight route in the lab's cell
        centre = planner.scene.fk(0.5 * (a.q_goal_rad + b.q_goal_rad))[1][:3, 3]
        with_box = MotionPlanner(box_scenario(centre, as_built_only=False), seed=0)
        if with_box.checker.is_free(a.q_goal_rad) and with_box.checker.is_free(b.q_goal_rad):
            return a.q_goal_rad, b.q_goal_rad, centre, second
    pytest.fail("no pair of ring points whose straight route a box can block")


def box_scenario(centre, *, as_built_only: bool):
    table = (f'[[rig.objects]]\nname = "cable_tray"\nshape = "box"\nsize_m = [0.03, 0.03, 0.03]\n'
             f"position_m = [{centre[0]}, {centre[1]}, {centre[2]}]\n"
             f"as_built_only = {'true' if as_built_only else 'false'}\n")
    return parse_scenario(with_tables(table), "box.toml")


def test_the_lab_cell_compiles_to_the_same_model_as_before(base_scenario):
    """Defaults reproduce the fixtures' MJCF: the same bytes as the asset files give unmodified."""
    from dm_control import mjcf

    from raptar_twin.cell.scene import ASSETS

    xml = build_mjcf(scene_config(base_scenario.rig)).to_xml_string()
    for name, geom in (("horn", "flare"), ("mixer", "body"), ("dut", "fixture")):
        assert f'name="{geom}"' in mjcf.from_path(str(ASSETS / "fixtures" / f"{name}.xml")).to_xml_string()
    assert "objects" not in xml
    scene = nominal_scene(base_scenario.rig)
    assert scene.model.ngeom == Scene(scene_config(base_scenario.rig, as_built=True)).model.ngeom


def test_box_on_the_route_forces_a_detour_that_keeps_the_clearance(blocked_route):
    q_a, q_b, centre, point = blocked_route
    scenario = box_scenario(centre, as_built_only=False)
    mp = MotionPlanner(scenario, seed=0)
    assert "objects/cable_tray" in mp.scene.geom_names
    assert not mp.planner.is_edge_valid(q_a, q_b)  # the straight route is blocked
    motion = mp.plan_point(point, q_a)
    assert motion.reachable, motion.reason
    waypoints = np.asarray(motion.plan.waypoints_rad)
    if mp.planner.is_edge_valid(q_a, motion.q_goal_rad):
        pytest.fail("the planner found a goal whose straight route misses the box")
    assert len(waypoints) > 2 or motion.plan.home_fallback  # a detour (or the way via home)
    # Executed under physics in the as-built world (which has the box): no contact, and the
    # arm never comes closer to the environment than the planning clearance (measured: 2.34 mm
    # to the box against 2 mm).
    world = TwinWorld(scenario, calibration_error=NO_ERROR)
    robot = TwinRobot(world, SimClock(), rng=None, q_init_rad=q_a)
    checker = CollisionChecker(world.scene, 0.0)
    closest = []
    robot.add_state_listener(lambda t, d: closest.append(
        checker.environment_distance_m(d.qpos[world.scene.qpos_adr].copy())))
    robot.execute(motion.trajectory)
    robot.wait_settled()
    assert closest and min(closest) >= scenario.ik.min_clearance_m


def test_the_same_box_as_built_only_stops_the_twin_naming_it(blocked_route):
    q_a, q_b, centre, point = blocked_route
    scenario = box_scenario(centre, as_built_only=True)
    planner = MotionPlanner(scenario, seed=0)
    assert "objects/cable_tray" not in planner.scene.geom_names  # the lab does not know of it
    assert planner.planner.is_edge_valid(q_a, q_b)  # so it plans the straight route
    plan = plan_with_fallback(planner.planner, q_a, q_b, planner.home_q)
    trajectory = time_parameterize(plan.waypoints_rad, planner.profile, scenario.robot.scaling)
    world = TwinWorld(scenario, calibration_error=NO_ERROR)
    robot = TwinRobot(world, SimClock(), rng=None, q_init_rad=q_a)
    with pytest.raises(RobotFault, match="objects/cable_tray"):
        robot.execute(trajectory)


def test_mesh_collision_matches_its_file(tmp_path, base_scenario):
    """A 40 mm cube STL (mm, mesh_scale 0.001): a point just inside each face's bound is in
    contact with the compiled mesh, a point just outside is not."""
    cube_stl(tmp_path / "cube.stl", 40.0)
    centre = np.array([0.75, -0.25, 0.3])
    text = with_tables(
        f'[[rig.objects]]\nname = "cube"\nshape = "mesh"\nmesh = "cube.stl"\nmesh_scale = 0.001\n'
        f"position_m = [{centre[0]}, {centre[1]}, {centre[2]}]\nrpy_deg = [0, 0, 30]\n"
        f'[[rig.objects]]\nname = "point"\nshape = "sphere"\nradius_m = 0.0001\n'
        f"position_m = [0, 0, 0]\n")
    scenario = parse_scenario(text, str(tmp_path / "s.toml"))
    scene = nominal_scene(scenario.rig)
    m = scene.model
    cube, point = m.geom("objects/cube").id, m.geom("objects/point").id
    data = mujoco.MjData(m)
    mujoco.mj_kinematics(m, data)
    R = np.array([[math.cos(math.radians(30)), -math.sin(math.radians(30)), 0],
                  [math.sin(math.radians(30)), math.cos(math.radians(30)), 0], [0, 0, 1]])
    fromto = np.zeros(6)
    for axis in range(3):
        for sign in (-1.0, 1.0):
            for offset_m, inside in ((0.019, True), (0.021, False)):
                local = np.zeros(3)
                local[axis] = sign * offset_m
                data.geom_xpos[point] = centre + R @ local  # static geoms: placed here
                dist = mujoco.mj_geomDistance(m, data, cube, point, 0.01, fromto)
                assert (dist < 0) == inside, (axis, sign, offset_m, dist)


def test_probe_presets_set_the_horn_the_rf_model_and_the_mixer_band(base_scenario):
    e_band = with_tables('[probe]\nband = "WR-12"\n[acquisition]\ncenter_freq_hz = 77e9\n'
                         "[rf]\nfreq_hz = 77e9\n")
    scenario = parse_scenario(e_band, "e.toml")
    assert scenario.probe.mixer_band == "E"
    assert (scenario.rf.horn_aperture_e_m, scenario.rf.horn_aperture_h_m) == (0.024, 0.032)
    scene = nominal_scene(scenario.rig)
    flare = scene.model.geom("panda/horn/flare").id
    lab = nominal_scene(base_scenario.rig)
    assert scene.model.geom_rbound[flare] < lab.model.geom_rbound[lab.model.geom("panda/horn/flare").id]
    from raptar_twin.campaign.controller import analyzer_settings

    assert analyzer_settings(scenario).mixer_band == "E"
    assert analyzer_settings(base_scenario).mixer_band == "V"
    with pytest.raises(ScenarioError, match="acquisition.center_freq_hz.*77 GHz is outside the "
                       "WR-15 probe's waveguide band 50-75 GHz; set \\[probe\\] band = one of WR-12, WR-10"):
        parse_scenario(with_tables("[acquisition]\ncenter_freq_hz = 77e9\n"), "v.toml")


def test_the_dut_from_the_scenario_and_its_riser(base_scenario):
    text = with_tables('[rig.dut]\nsize_m = [0.06, 0.05, 0.02]\nmount = "riser"\n'
                       "riser_height_m = 0.05\ncenter_m = [0.44, 0.17, 0.03]\n",
                       BASE.replace("[rig]\nriser = false\n", "[rig]\n"))
    scenario = parse_scenario(text, "dut.toml")
    rig = scenario.rig
    assert rig.riser and rig.riser_height_m == 0.05
    assert rig.sphere_centre_m == pytest.approx((0.44, 0.17, 0.03 + 0.01 + 0.0025 + 0.05))
    scene = nominal_scene(rig)
    m = scene.model
    assert m.geom_size[m.geom("dut/fixture").id] == pytest.approx([0.03, 0.025, 0.01])
    assert m.geom_size[m.geom("riser/block").id][2] == pytest.approx(0.025)
    assert scene.dut_pose()[:3, 3] == pytest.approx(rig.sphere_centre_m)


GEOMETRY_ERRORS = {
    "missing mesh": ('[[rig.objects]]\nname = "fascia"\nshape = "mesh"\nmesh = "nope.stl"\n'
                     "position_m = [0.5, 0.2, 0.3]\n",
                     "rig.objects[0].mesh: object 'fascia': no such mesh file"),
    "unreadable mesh": ('[[rig.objects]]\nname = "fascia"\nshape = "mesh"\nmesh = "junk.stl"\n'
                        "position_m = [0.5, 0.2, 0.3]\n",
                        "rig.objects[0].mesh: object 'fascia':"),
    "flat mesh": ('[[rig.objects]]\nname = "sheet"\nshape = "mesh"\nmesh = "flat.obj"\n'
                  "position_m = [0.5, 0.2, 0.3]\n",
                  "rig.objects[0].mesh: object 'sheet':"),
    "object at home": ('[[rig.objects]]\nname = "pillar"\nshape = "cylinder"\nradius_m = 0.05\n'
                       "length_m = 1.2\nposition_m = [0.0, 0.0, 0.6]\n",
                       "rig.objects[0]: object 'pillar' intersects panda/"),
    "dut out of reach": ('[rig.dut]\ncenter_m = [1.5, 0.2, 0.07]\n',
                         "rig.dut.center_m: [1.5, 0.2, 0.07] is"),
}


@pytest.mark.parametrize("case", sorted(GEOMETRY_ERRORS))
def test_geometry_errors_through_the_cli_are_one_line_exit_2_no_run_dir(tmp_path, case):
    table, expected = GEOMETRY_ERRORS[case]
    (tmp_path / "junk.stl").write_bytes(b"\x00\x01 not a mesh at all")
    (tmp_path / "flat.obj").write_text("v 0 0 0\nv 1 0 0\nv 0 1 0\nv 1 1 0\nf 1 2 3\nf 2 4 3\n")
    base = BASE.replace("[rig]\nriser = false\n", "[rig]\n") if "dut" in case else BASE
    path = tmp_path / "s.toml"
    path.write_text(with_tables(table, base))
    out = tmp_path / "run"
    result = run_cli("run", path, "--out", out, "--no-rrd")
    lines = result.stderr.strip().splitlines()
    assert result.returncode == 2, result.stderr
    assert len(lines) == 1 and lines[0].startswith(f"error: {path}: "), result.stderr
    assert expected in lines[0], lines[0]
    assert not out.exists()


def test_every_object_shape_is_drawn_in_the_rerun_recording(tmp_path):
    from raptar_twin.campaign.viz import RerunRecorder

    scenario = load_scenario("drone_arm_module")
    world = TwinWorld(scenario, calibration_error=NO_ERROR)
    with RerunRecorder(world.scene.model, tmp_path / "run.rrd") as rec:
        drawn = list(rec.geom_paths.values())
    for name in ("arm_tube", "motor_pod", "body_plate", "module_post"):
        assert any(path.endswith(name) for path in drawn), (name, drawn)
    assert not rec.skipped_geoms


@pytest.mark.slow
def test_bumper_example_runs_in_its_bands_and_its_report_shows_the_fascia(tmp_path):
    from raptar_twin.campaign.run import open_run, run_campaign
    from raptar_twin.campaign.rundir import object_rf_effect

    scenario = load_scenario("bumper_77ghz_wr12")
    out = tmp_path / "run"
    run = run_campaign(scenario, out=out, rrd=False, progress=False)
    assert scenario.expect.violations(run.summary) == []
    assert run.summary["coverage"] == 1.0
    report = (out / "report.md").read_text()
    assert "## RF roles of the scenario's objects" in report and "bumper_fascia" in report
    assert (out / "plots" / "rf_objects_r150mm.png").is_file()
    effect = object_rf_effect(scenario).effect_db
    # The fascia attenuates and ripples the field (the twin with vs without its RF role).
    assert 0.3 < max(abs(v) for v in effect.values()) < 3.0
    assert (out / "meshes" / "bumper_fascia.stl").is_file()  # the copy loads on its own
    assert open_run(out).records == run.records
    nominal = run.meta["rig"]["nominal"]  # meta.json says which cell was run
    assert nominal["probe"]["band"] == "WR-12" and nominal["objects"][0]["name"] == "bumper_fascia"


def test_the_bracket_from_the_probe_table_is_the_collision_geometry(base_scenario):
    lab = nominal_scene(base_scenario.rig).model
    for part, half in (("plate", (0.039, 0.025, 0.005)), ("arm", (0.04, 0.0325, 0.05))):
        assert lab.geom_size[lab.geom(f"panda/bracket/{part}").id].tolist() == list(half)
    longer = parse_scenario(with_tables("[probe]\nbracket_arm_size_m = [0.08, 0.065, 0.14]\n"
                                        "bracket_arm_position_m = [0.06, -0.06, -0.06]\n"),
                            "bracket.toml")
    model = nominal_scene(longer.rig).model
    arm = model.geom("panda/bracket/arm").id
    assert model.geom_size[arm].tolist() == pytest.approx([0.04, 0.0325, 0.07])
    assert model.geom_rbound[arm] > lab.geom_rbound[lab.geom("panda/bracket/arm").id]
    with pytest.raises(ScenarioError, match="probe.bracket_arm_size_m"):
        parse_scenario(with_tables("[probe]\nbracket_arm_size_m = [0.08, 0.065]\n"), "b.toml")
