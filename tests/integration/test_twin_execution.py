"""The real cell: every Table IV point planned, paths independently re-checked, trajectories
executed under MuJoCo physics end on the planned flange pose at quasi-static speed and
acceleration, faults are physical."""

from __future__ import annotations

import copy
import math
import re

import mujoco
import numpy as np
import pytest

from raptar_twin.arm import get_profile
from raptar_twin.backends.clock import SimClock
from raptar_twin.backends.twin import CalibrationError, TwinRobot, TwinWorld
from raptar_twin.cell.collision import CollisionChecker
from raptar_twin.cell.scene import Obstacle
from raptar_twin.errors import RobotFault
from raptar_twin.geometry import pose_error
from raptar_twin.motion.point_motion import MotionPlanner
from raptar_twin.motion.joint_planner import plan_with_fallback
from raptar_twin.scenario.grid import scan_points
from raptar_twin.scenario.loader import load_scenario

from ..cli_helpers import run_cli
from ..conftest import TABLE_IV, scenario_path

pytestmark = pytest.mark.slow  # whole campaigns; `-m 'not slow'` is the fast set

DENSE_STEP_RAD = math.radians(0.25)
SETTLED_POSITION_TOL_M = 0.5e-3
SETTLED_ROTATION_TOL_RAD = math.radians(0.05)
NO_ERROR = CalibrationError((0.0, 0.0, 0.0), (0.0, 0.0, 0.0))
# The paper's quasi-static motion: 5 % of the Panda's velocity and acceleration limits
# (datasheet values, independent of raptar_twin.arm). Physics adds the position servo's
# tracking transients (measured: at most 0.065 of the limit), so the executed arm must stay
# below 10 % of both.
LAB_SCALING = 0.05
DATASHEET_DQ_RAD_S = np.array([2.175, 2.175, 2.175, 2.175, 2.61, 2.61, 2.61])
DATASHEET_DDQ_RAD_S2 = np.array([15.0, 7.5, 10.0, 12.5, 15.0, 20.0, 20.0])
QUASI_STATIC_RATIO = 0.1
COMMAND_REL_TOL = 1e-6


def dense_path_is_free(checker: CollisionChecker, waypoints: np.ndarray) -> bool:
    """Independent re-check: every 0.25 deg (max joint) along each straight edge."""
    for a, b in zip(waypoints[:-1], waypoints[1:]):
        n = max(1, int(math.ceil(np.max(np.abs(b - a)) / DENSE_STEP_RAD)))
        for s in np.linspace(0.0, 1.0, n + 1):
            if not checker.check(a + s * (b - a)).free:
                return False
    return True


@pytest.mark.parametrize("name", sorted(TABLE_IV))
def test_table_iv_planned_checked_and_executed_physically(name):
    scenario = load_scenario(scenario_path(name))
    planner = MotionPlanner(scenario, seed=0)
    independent = CollisionChecker(planner.scene, 0.0)  # own model copy, no margin
    world = TwinWorld(scenario, calibration_error=NO_ERROR)
    robot = TwinRobot(world, SimClock(), rng=None)
    profile = get_profile(scenario.robot.profile)
    assert scenario.robot.scaling == LAB_SCALING
    worst_p, worst_r, worst_speed, worst_accel = 0.0, 0.0, 0.0, 0.0
    for point in scan_points(scenario.grid):
        motion = planner.plan_point(point, robot.joint_positions())
        assert motion.reachable, (point, motion.reason)
        assert dense_path_is_free(independent, np.asarray(motion.plan.waypoints_rad)), point
        commanded = motion.trajectory
        assert np.all(np.abs(commanded.dq_rad_s) <=
                      LAB_SCALING * DATASHEET_DQ_RAD_S * (1 + COMMAND_REL_TOL)), point
        assert np.all(np.abs(commanded.ddq_rad_s2) <=
                      LAB_SCALING * DATASHEET_DDQ_RAD_S2 * (1 + COMMAND_REL_TOL)), point
        result = robot.execute(commanded)
        robot.wait_settled()
        T_planned, _ = planner.scene.fk(motion.q_goal_rad)
        dp, dr = pose_error(robot.flange_pose(), T_planned)
        worst_p, worst_r = max(worst_p, dp), max(worst_r, dr)
        worst_speed = max(worst_speed, result.max_speed_ratio)
        worst_accel = max(worst_accel, result.max_accel_ratio)
        assert result.min_limit_margin_rad >= 0.0, point
        assert profile.contains(robot.joint_positions())
    assert worst_p < SETTLED_POSITION_TOL_M and worst_r < SETTLED_ROTATION_TOL_RAD, (worst_p, worst_r)
    # 5 % scaling: the physical arm stays far below its velocity and acceleration limits.
    assert worst_speed < QUASI_STATIC_RATIO and worst_accel < QUASI_STATIC_RATIO, \
        (worst_speed, worst_accel)


def test_fallback_via_home_in_the_cell():
    """An obstacle blocks the straight route; with no time for the planner, only home helps."""
    scenario = load_scenario(scenario_path("table4_8cm_20deg"))
    base = MotionPlanner(scenario)
    home = base.home_q
    q_a = home + np.array([0.45, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0])
    q_b = home + np.array([-0.45, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0])
    # Start and goal sit lower than home (q2 + 0.25 rad), so a pillar at the probe position of
    # the straight route's midpoint blocks that route but not home.
    q_a[1] += 0.25
    q_b[1] += 0.25
    mid = 0.5 * (q_a + q_b)
    probe_mid = base.scene.fk(mid)[1][:3, 3]
    from raptar_twin.cell.scene import Scene, scene_config

    pillar = Obstacle("pillar", (0.02, 0.02, 0.02), tuple(probe_mid))
    scene = Scene(scene_config(scenario.rig, obstacles=(pillar,)))
    mp = MotionPlanner(scenario, scene=scene, seed=0)
    mp.planner.timeout_s = 0.0  # the direct OMPL attempt gets no time
    assert mp.checker.is_free(q_a) and mp.checker.is_free(q_b) and mp.checker.is_free(home)
    assert not mp.planner.is_edge_valid(q_a, q_b)
    result = plan_with_fallback(mp.planner, q_a, q_b, home)
    assert result.home_fallback
    assert np.allclose(result.waypoints_rad[0], q_a) and np.allclose(result.waypoints_rad[-1], q_b)
    assert any(np.allclose(w, home) for w in result.waypoints_rad)
    assert dense_path_is_free(CollisionChecker(scene, 0.0), np.asarray(result.waypoints_rad))


def test_obstacle_only_in_the_as_built_world_stops_the_arm_naming_the_contact():
    scenario = load_scenario(scenario_path("table4_8cm_20deg"))
    planner = MotionPlanner(scenario, seed=0)
    point = scan_points(scenario.grid)[5]
    motion = planner.plan_point(point, planner.home_q)
    assert motion.reachable
    # Halfway along the planned motion, in the probe's way: the nominal world has no such box.
    q_mid = motion.trajectory.sample(0.5 * motion.trajectory.duration_s)
    probe_mid = planner.scene.fk(q_mid)[1][:3, 3]
    box = Obstacle("stray_cable_tray", (0.015, 0.015, 0.015), tuple(probe_mid))
    world = TwinWorld(scenario, calibration_error=NO_ERROR, obstacles=(box,))
    robot = TwinRobot(world, SimClock(), rng=None)
    with pytest.raises(RobotFault) as info:
        robot.execute(motion.trajectory)
    assert "stray_cable_tray" in str(info.value)
    assert "panda/" in str(info.value)
    with pytest.raises(RobotFault, match="fault state"):  # stays faulted until recovered
        robot.execute(motion.trajectory)


def test_bench_planners_rows_for_the_three_planners():
    result = run_cli("bench-planners", scenario_path("table4_8cm_20deg"), "--planners",
                     "RRTConnect,BITstar,PRMstar", "--max-points", "4", "--timeout-s", "1",
                     "--json")
    assert result.returncode == 0, result.stderr
    import json

    rows = json.loads(result.stdout.strip().splitlines()[-1])["rows"]
    assert [r["planner"] for r in rows] == ["RRTConnect", "BITstar", "PRMstar"]
    for r in rows:
        assert r["success_rate"] == 1.0 and r["time_mean_s"] > 0
        assert r["path_length_rad_mean"] > 0 and r["problems"] == 4
    assert "nanobind" not in result.stderr and "leaked" not in result.stderr


def _step_by_step(robot: TwinRobot, trajectory) -> tuple[np.ndarray, np.ndarray, int | None]:
    """What the twin's motion is by definition: one mj_step per command on a copy of its data,
    with the contact check after every step."""
    m, d = robot.model, copy.deepcopy(robot.data)
    n = int(math.ceil(trajectory.duration_s / robot.dt_s))
    ref = trajectory.sample(np.arange(1, n + 1) * robot.dt_s)
    for k in range(n):
        d.ctrl[:] = ref[k]
        mujoco.mj_step(m, d)
        if d.ncon:
            return d.qpos.copy(), d.qvel.copy(), k
    return d.qpos.copy(), d.qvel.copy(), None


def test_rolled_out_motion_is_the_per_step_simulation_to_the_bit():
    scenario = load_scenario(scenario_path("table4_8cm_20deg"))
    planner = MotionPlanner(scenario, seed=0)
    robot = TwinRobot(TwinWorld(scenario, calibration_error=NO_ERROR), SimClock(), rng=None)
    for point in scan_points(scenario.grid)[:4]:
        motion = planner.plan_point(point, robot.joint_positions())
        q_ref, dq_ref, contact = _step_by_step(robot, motion.trajectory)
        assert contact is None
        robot.execute(motion.trajectory)
        assert np.array_equal(robot.data.qpos, q_ref) and np.array_equal(robot.data.qvel, dq_ref)
        robot.wait_settled()
    # A contact stops the motion at the step the per-step check finds it, in that state.
    point = scan_points(scenario.grid)[5]
    motion = planner.plan_point(point, robot.joint_positions())
    q_mid = motion.trajectory.sample(0.5 * motion.trajectory.duration_s)
    box = Obstacle("stray_box", (0.015, 0.015, 0.015), tuple(planner.scene.fk(q_mid)[1][:3, 3]))
    blocked = TwinRobot(TwinWorld(scenario, calibration_error=NO_ERROR, obstacles=(box,)),
                        SimClock(), rng=None, q_init_rad=robot.joint_positions())
    q_ref, _, contact = _step_by_step(blocked, motion.trajectory)
    assert contact is not None
    with pytest.raises(RobotFault) as info:
        blocked.execute(motion.trajectory)
    at_s = float(re.search(r"at t = ([0-9.]+) s", str(info.value)).group(1))
    assert at_s == pytest.approx(contact * blocked.dt_s, abs=1e-9)
    assert np.allclose(blocked.data.qpos, q_ref, atol=1e-12)
    assert blocked.data.ncon > 0


def test_physics_without_visual_geoms_is_the_full_cells_physics_to_the_bit():
    scenario = load_scenario(scenario_path("table4_8cm_20deg"))
    planner = MotionPlanner(scenario, seed=0)
    robot = TwinRobot(TwinWorld(scenario, calibration_error=NO_ERROR), SimClock(), rng=None)
    full, physics = robot.scene.model, robot.model
    assert physics.ngeom < full.ngeom
    # Sites keep their ids (the probe, flange and DUT frames are read by id from either model).
    assert [physics.site(i).name for i in range(physics.nsite)] == \
        [full.site(i).name for i in range(full.nsite)]
    collidable = (full.geom_contype != 0) | (full.geom_conaffinity != 0)
    assert [physics.geom(i).name for i in range(physics.ngeom)] == \
        [full.geom(int(i)).name for i in np.flatnonzero(collidable)]
    motion = planner.plan_point(scan_points(scenario.grid)[3], robot.joint_positions())
    m = copy.copy(full)
    m.opt.timestep = robot.dt_s
    d = mujoco.MjData(m)
    d.qpos[:], d.ctrl[:] = robot.data.qpos, robot.data.ctrl
    mujoco.mj_forward(m, d)
    n = int(math.ceil(motion.trajectory.duration_s / robot.dt_s))
    for q_cmd in motion.trajectory.sample(np.arange(1, n + 1) * robot.dt_s):
        d.ctrl[:] = q_cmd
        mujoco.mj_step(m, d)
    robot.execute(motion.trajectory)
    assert np.array_equal(robot.data.qpos, d.qpos) and np.array_equal(robot.data.qvel, d.qvel)
