"""Injected faults: the [faults] / [recovery] tables, the twin robot's reflex and lost link, and
the injector's once-per-run bookkeeping."""

from __future__ import annotations

import numpy as np
import pytest

from raptar_twin.backends.clock import SimClock
from raptar_twin.backends.faults import FaultInjector
from raptar_twin.backends.pxa.emulator import standalone_emulator
from raptar_twin.backends.pxa.server import serve_analyzer
from raptar_twin.backends.twin import CalibrationError, TwinRobot, TwinWorld
from raptar_twin.errors import RobotFault, ScenarioError
from raptar_twin.motion.point_motion import MotionPlanner
from raptar_twin.records import PointRecord
from raptar_twin.scenario.grid import scan_points
from raptar_twin.scenario.faults_spec import FaultSpec
from raptar_twin.scenario.loader import load_scenario
from raptar_twin.scenario.spec import parse_scenario

from ..conftest import scenario_path

GRID = '''name = "f"
[[grid.shells]]
radius_m = 0.08
dphi_deg = 90
theta_deg = [20, 40]
'''
POINTS = 8
RECOVERY_S = 4.0
NO_ERROR = CalibrationError((0.0, 0.0, 0.0), (0.0, 0.0, 0.0))


def _parse(extra: str):
    return parse_scenario(GRID + extra, "f.toml")


def test_faults_and_recovery_are_read_typed():
    s = _parse("[faults]\nreflex_at = [1, 5]\nlost_link_at = [7]\nreflex_recovery_s = 2\n"
               "[recovery]\npoint_attempts = 2\nreacquire_invalid = 1\n")
    assert s.faults.reflex_at == (1, 5) and s.faults.lost_link_at == (7,)
    assert s.faults.robot_faults and not s.faults.analyzer_faults
    assert s.recovery.point_attempts == 2 and s.recovery.reacquire_invalid == 1
    assert not _parse("").faults.any


@pytest.mark.parametrize("extra,field,problem", [
    ("[faults]\nreflex_at = [8]\n", "faults.reflex_at[0]", "must be < 8"),
    ("[faults]\ndut_off_at = [2, 2]\n", "faults.dut_off_at", "twice"),
    ("[faults]\nreflex_at = 3\n", "faults.reflex_at", "array of point indices"),
    ("[faults]\nreflexes = [1]\n", "faults.reflexes", "unknown field"),
    ("[faults]\nreflex_probability = 0.9\n", "faults.reflex_probability", "<= 0.5"),
    ("[recovery]\npoint_attempts = 0\n", "recovery.point_attempts", ">= 1"),
    ("[acquisition]\nmin_snr_db = -1\n", "acquisition.min_snr_db", ">= 0"),
])
def test_bad_fault_tables_name_the_field(extra, field, problem):
    with pytest.raises(ScenarioError) as info:
        _parse(extra)
    assert info.value.field == field and problem in info.value.problem


@pytest.fixture(scope="module")
def motion_and_world():
    scenario = load_scenario(scenario_path("table4_8cm_20deg"))
    planner = MotionPlanner(scenario, seed=0)
    motion = planner.plan_point(scan_points(scenario.grid)[5], planner.home_q)
    assert motion.reachable
    return motion, TwinWorld(scenario, calibration_error=NO_ERROR), planner


def test_a_reflex_stops_half_way_and_recovery_costs_its_time(motion_and_world):
    motion, world, planner = motion_and_world
    clock = SimClock()
    robot = TwinRobot(world, clock, rng=None)
    robot.inject_fault("reflex", "joint reflex (test)", RECOVERY_S)
    with pytest.raises(RobotFault) as info:
        robot.execute(motion.trajectory)
    assert info.value.recoverable and "joint reflex (test)" in str(info.value)
    half_s = motion.trajectory.duration_s / 2
    assert clock.now_s() == pytest.approx(half_s, abs=0.01)
    target = motion.trajectory.q_rad[-1]
    start = motion.trajectory.q_rad[0]
    stopped = robot.joint_positions()
    assert 0.1 < np.linalg.norm(stopped - start) / np.linalg.norm(target - start) < 0.95
    with pytest.raises(RobotFault, match="fault state"):
        robot.execute(motion.trajectory)
    robot.recover()
    assert clock.now_s() == pytest.approx(half_s + RECOVERY_S, abs=0.01)
    robot.wait_settled()
    again = planner.plan_point(scan_points(world.scenario.grid)[5], robot.joint_positions())
    robot.execute(again.trajectory)  # moves again, and the fault does not come back
    robot.wait_settled()
    assert np.max(np.abs(robot.joint_positions() - again.trajectory.q_rad[-1])) < 1e-3


def test_a_lost_link_cannot_be_recovered(motion_and_world):
    motion, world, _ = motion_and_world
    robot = TwinRobot(world, SimClock(), rng=None)
    robot.inject_fault("lost_link", "robot link lost (test)")
    with pytest.raises(RobotFault) as info:
        robot.execute(motion.trajectory)
    assert not info.value.recoverable
    with pytest.raises(RobotFault, match="link lost"):
        robot.recover()
    with pytest.raises(ValueError, match="valid: reflex, lost_link"):
        robot.inject_fault("brownout", "x")


def test_each_fault_fires_once_and_not_again_after_resume(motion_and_world):
    _, world, _ = motion_and_world
    robot = TwinRobot(world, SimClock(), rng=None)
    emulator = standalone_emulator()
    points = scan_points(world.scenario.grid)
    spec = FaultSpec(reflex_at=(3,), analyzer_stall_at=(3,), garbled_trace_at=(4,))
    with serve_analyzer(emulator) as server:
        injector = FaultInjector(spec, seed=0, robot=robot, emulator=emulator, server=server)
        injector.on_point_start(points[3])
        injector.on_point_start(points[3])  # the retry of the same point
        assert injector.armed == [(3, "reflex"), (3, "analyzer_stall")]
        fault = PointRecord(index=4, phi_deg=points[4].phi_deg, theta_deg=points[4].theta_deg,
                            radius_m=points[4].radius_m, status="fault", reason="x")
        resumed = FaultInjector(spec, seed=0, robot=robot, emulator=emulator, server=server)
        resumed.replay([fault])
        resumed.on_point_start(points[4])
        assert resumed.armed == []


def test_random_reflexes_are_a_function_of_seed_and_point():
    spec = FaultSpec(reflex_probability=0.3)
    draws = [[FaultInjector(spec, seed).faults_at(i) for i in range(200)] for seed in (0, 0, 1)]
    assert draws[0] == draws[1] != draws[2]
    hits = sum(kinds == ["reflex"] for kinds in draws[0])
    assert 30 <= hits <= 90  # binomial(200, 0.3): mean 60, sd 6.5
