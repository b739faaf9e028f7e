"""The live safety shadow stops a franky-sim motion that would pass too close to the DUT fixture.

The motion is built by the test (no planner, no validity check): from the planned pose above the
DUT, straight down in joint space into the fixture. franky-sim has no DUT, so without the shadow
the arm would simply go there.
"""

from __future__ import annotations

import time

import mujoco
import numpy as np
import pytest

from raptar_twin.arm import FR3
from raptar_twin.backends.franka import FrankaRobot
from raptar_twin.cell.collision import CollisionChecker
from raptar_twin.cell.safety import SafetyShadow
from raptar_twin.errors import SafetyViolation
from raptar_twin.motion.point_motion import MotionPlanner
from raptar_twin.motion.trajectory import time_parameterize
from raptar_twin.scenario.grid import scan_points
from raptar_twin.scenario.loader import load_scenario
from tests.conftest import scenario_path

LAB_SCALING = 0.05  # the lab's quasi-static 5 %
TARGET_PENETRATION_M = 0.010  # the commanded goal is 10 mm inside the DUT fixture
DESCENT_STEP_M = 0.001
LINE_SAMPLES = 2000
REST_SPEED_RAD_S = 1e-3
REST_WAIT_S = 3.0


@pytest.fixture(scope="module")
def scenario(tmp_path_factory):
    path = tmp_path_factory.mktemp("shadow") / "shadow_fr3.toml"
    path.write_text(scenario_path("table4_8cm_20deg").read_text()
                    + '\n[robot]\nprofile = "fr3"\n')
    return load_scenario(path)


def _descend_into_dut(scene, q_start: np.ndarray, checker: CollisionChecker) -> np.ndarray:
    """Move the probe straight down (resolved-rate on the probe site) until it is
    TARGET_PENETRATION_M inside a DUT geom."""
    model, data = scene.model, mujoco.MjData(scene.model)
    jacp, jacr = np.zeros((3, model.nv)), np.zeros((3, model.nv))
    q = np.array(q_start, dtype=float)
    for _ in range(400):
        report = checker.check(q)
        dut = [c for c in report.contacts if "dut/" in c.geom_a + c.geom_b]
        if dut and min(c.distance_m for c in dut) <= -TARGET_PENETRATION_M:
            return q
        data.qpos[scene.qpos_adr] = q
        mujoco.mj_kinematics(model, data)
        mujoco.mj_comPos(model, data)
        mujoco.mj_jacSite(model, data, jacp, jacr, scene.probe_site)
        J = np.vstack([jacp, jacr])[:, scene.dof_adr]
        q = q + np.linalg.pinv(J) @ np.array([0, 0, -DESCENT_STEP_M, 0, 0, 0])
    raise AssertionError("probe never reached the DUT going down")


def _line_profile(checker: CollisionChecker, a: np.ndarray, b: np.ndarray):
    """(first s below the clearance, first s in contact) along the straight edge a -> b."""
    s_clear = s_touch = None
    for s in np.linspace(0.0, 1.0, LINE_SAMPLES):
        q = a + s * (b - a)
        if s_clear is None and not checker.is_free(q):
            s_clear = s
        if s_touch is None and checker.check(q).penetrating:
            s_touch = s
            break
    return s_clear, s_touch


def _pair_distance_m(checker: CollisionChecker, q: np.ndarray, geom_a: str, geom_b: str) -> float:
    checker.check(q)  # poses the checker's model at q
    m, d = checker.model, checker.data
    return mujoco.mj_geomDistance(m, d, m.geom(geom_a).id, m.geom(geom_b).id, 0.1, np.zeros(6))


def _wait_still(robot: FrankaRobot) -> np.ndarray:
    deadline = time.monotonic() + REST_WAIT_S
    while time.monotonic() < deadline:
        if np.max(np.abs(robot.joint_velocities())) < REST_SPEED_RAD_S:
            break
        time.sleep(0.01)
    return robot.joint_positions()


def test_shadow_stops_a_motion_into_the_dut_before_it_gets_there(scenario, franky_sim_factory):
    planner = MotionPlanner(scenario, seed=0)
    above = planner.plan_point(scan_points(scenario.grid)[0], planner.home_q)  # theta 0, 8 cm
    assert above.reachable, above.reason
    q_above = above.q_goal_rad
    scene = planner.scene
    min_clearance = scenario.ik.min_clearance_m
    checker = CollisionChecker(scene, min_clearance)
    q_bad = _descend_into_dut(scene, q_above, checker)
    assert FR3.contains(q_bad)  # only the shadow can object, not the joint-limit check
    s_clear, s_touch = _line_profile(checker, q_above, q_bad)
    assert s_clear is not None and s_touch is not None and s_clear < s_touch

    sim = franky_sim_factory(q_above)
    shadow = SafetyShadow(scene, min_clearance)
    robot = FrankaRobot(sim.host, FR3, LAB_SCALING, shadow=shadow)
    try:
        trajectory = time_parameterize(np.array([q_above, q_bad]), FR3, LAB_SCALING)
        with pytest.raises(SafetyViolation) as info:
            robot.execute(trajectory)
        q_rest = _wait_still(robot)
    finally:
        robot.close()

    message = str(info.value)
    assert "dut/" in message and "mm" in message and "\n" not in message
    stop = shadow.stopped
    assert stop is not None and "dut/" in stop.contact.geom_a + stop.contact.geom_b
    assert 0.0 <= stop.contact.distance_m < min_clearance  # caught in the margin, not in contact
    assert shadow.cycles > 10  # it watched the motion, it did not just refuse it
    # Where the arm came to rest: on the commanded line, past the clearance boundary at most by
    # a poll's travel, and short of the fixture.
    d = q_bad - q_above
    s_rest = float((q_rest - q_above) @ d / (d @ d))
    assert s_rest < s_touch
    assert not checker.check(q_rest).penetrating
    rest_gap_m = _pair_distance_m(checker, q_rest, stop.contact.geom_a, stop.contact.geom_b)
    assert rest_gap_m > 0.5 * min_clearance  # within a poll's travel of the boundary
