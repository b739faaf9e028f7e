"""joint_planner.py on synthetic joint-space worlds (no scene): obstacles are boxes in (q1, q2)."""

from __future__ import annotations

import dataclasses
import math
import subprocess
import sys
import textwrap

import numpy as np
import pytest

from raptar_twin.arm import PANDA
from raptar_twin.errors import PlanningFailure
from raptar_twin.motion.joint_planner import (
    PLANNERS,
    JointSpacePlanner,
    PlannerSettings,
    PlanResult,
    path_length_rad,
    plan_with_fallback,
)

DENSE_STEP_RAD = math.radians(0.25)  # the independent dense re-check resolution
JOINT_STEP_RAD = math.radians(1.0)
PROBE_STEP_M = 0.002
STEP_TOL = 1e-9  # float slack on the step criteria
EXACT_TOL_RAD = 1e-12

HOME = np.array([0.15, -0.16, 0.22, -2.41, 0.10, 2.25, 0.6])


def with_q12(q1: float, q2: float) -> np.ndarray:
    q = HOME.copy()
    q[0], q[1] = q1, q2
    return q


# The planner checks edges at discrete states; a state between two checked ones is within half a
# joint step of one of them. As in the real cell (collision margin = minimum clearance), the
# planner therefore sees every obstacle inflated by half a step, and the independent dense check
# tests the true obstacle: a path that passes it never touched the true box.
PLANNER_MARGIN_RAD = 0.5 * JOINT_STEP_RAD + 1e-9


def box_world(*boxes, margin_rad: float = 0.0):
    """Validity callable rejecting open boxes ((q1_lo, q1_hi), (q2_lo, q2_hi)) grown by
    ``margin_rad`` on every side; counts its calls."""
    m = margin_rad

    def is_valid(q: np.ndarray) -> bool:
        is_valid.calls += 1
        return not any(b[0][0] - m < q[0] < b[0][1] + m and b[1][0] - m < q[1] < b[1][1] + m
                       for b in boxes)

    is_valid.calls = 0
    return is_valid


# A block in the middle of the (q1, q2) plane: start and goal on either side of it.
BLOCK = ((-0.3, 0.3), (-0.8, 1.2))
START = with_q12(-1.0, 0.0)
GOAL = with_q12(1.0, 0.0)


def dense_path_valid(waypoints: np.ndarray, is_valid) -> bool:
    """Independent check: every edge sampled at <= 0.25 deg per joint, plus joint limits."""
    lo, hi = np.array(PANDA.q_min_rad), np.array(PANDA.q_max_rad)
    for a, b in zip(waypoints[:-1], waypoints[1:]):
        n = max(1, math.ceil(np.max(np.abs(b - a)) / DENSE_STEP_RAD))
        for t in np.linspace(0.0, 1.0, n + 1):
            q = a + t * (b - a)
            if not is_valid(q) or np.any(q < lo) or np.any(q > hi):
                return False
    return True


def test_straight_line_used_when_free_without_calling_a_planner():
    # timeout 0: any planner call would fail, so success proves the straight edge was used.
    is_valid = box_world()
    planner = JointSpacePlanner(PANDA, is_valid, PlannerSettings(timeout_s=0.0, seed=1))
    result = planner.plan(START, GOAL)
    assert result.straight_line and not result.home_fallback
    assert result.planner == "RRTConnect"
    np.testing.assert_array_equal(result.waypoints_rad, np.vstack([START, GOAL]))
    assert result.path_length_rad == pytest.approx(np.abs(GOAL - START).sum())
    # The edge was checked at 1 deg: 2 rad of q1 -> at least 115 states.
    assert is_valid.calls >= math.ceil(2.0 / JOINT_STEP_RAD)


def test_edge_states_respect_the_joint_step_and_include_both_ends():
    planner = JointSpacePlanner(PANDA, box_world())
    qa, qb = START, with_q12(1.0, 0.7)
    states = planner.edge_states(qa, qb)
    np.testing.assert_array_equal(states[0], qa)
    np.testing.assert_allclose(states[-1], qb, atol=EXACT_TOL_RAD)
    steps = np.abs(np.diff(states, axis=0)).max(axis=1)
    assert steps.max() <= JOINT_STEP_RAD + STEP_TOL
    assert len(states) - 1 == math.ceil(2.0 / JOINT_STEP_RAD)  # no needless refinement


def planar_probe(q: np.ndarray) -> np.ndarray:
    """Planar 3-link arm (0.5, 0.4, 0.3 m) driven by q1, q2, q4: long levers like the Panda's."""
    a1, a2, a3 = q[0], q[0] + q[1], q[0] + q[1] + q[3]
    return np.array([
        0.5 * math.cos(a1) + 0.4 * math.cos(a2) + 0.3 * math.cos(a3),
        0.5 * math.sin(a1) + 0.4 * math.sin(a2) + 0.3 * math.sin(a3),
        0.0,
    ])


def test_edge_states_respect_the_probe_step_adaptively():
    planner = JointSpacePlanner(PANDA, box_world(), probe_position=planar_probe)
    # q1 swings the whole arm (1.2 m lever: ~21 mm per degree); q6 moves nothing here.
    qa = HOME.copy()
    qb = HOME.copy()
    qb[0] += 0.5
    qb[5] -= 0.5
    states = planner.edge_states(qa, qb)
    probe = np.array([planar_probe(q) for q in states])
    chords = np.linalg.norm(np.diff(probe, axis=0), axis=1)
    assert chords.max() <= PROBE_STEP_M + STEP_TOL
    assert np.abs(np.diff(states, axis=0)).max() <= JOINT_STEP_RAD + STEP_TOL
    joint_only = math.ceil(0.5 / JOINT_STEP_RAD)
    assert len(states) - 1 > 5 * joint_only  # the probe criterion was the finer one
    # Adaptive, not uniformly over-fine: within 2x of the chord-length lower bound.
    assert len(states) - 1 <= 2 * math.ceil(chords.sum() / PROBE_STEP_M)
    # A wrist-only move does not move the planar probe: the joint step alone applies.
    qc = HOME.copy()
    qc[5] -= 0.5
    assert len(planner.edge_states(HOME, qc)) - 1 == joint_only


@pytest.mark.parametrize("seed", [0, 1, 2, 3, 4])
def test_obstacle_forces_the_planner_and_every_path_passes_the_dense_check(seed):
    planner = JointSpacePlanner(PANDA, box_world(BLOCK, margin_rad=PLANNER_MARGIN_RAD),
                                PlannerSettings(seed=seed))
    assert not planner.is_edge_valid(START, GOAL)
    result = planner.plan(START, GOAL)
    assert not result.straight_line and not result.home_fallback
    w = result.waypoints_rad
    assert len(w) >= 3
    np.testing.assert_array_equal(w[0], START)
    np.testing.assert_array_equal(w[-1], GOAL)
    assert dense_path_valid(w, box_world(BLOCK))
    assert result.path_length_rad == pytest.approx(path_length_rad(w))
    # Going around the block needs q2 below -0.8 (or above 1.2) and back: >= 2 + 1.6 rad.
    assert result.path_length_rad >= 3.6 - 1e-9


@pytest.mark.parametrize("name", sorted(PLANNERS))
def test_every_planner_finds_a_valid_path(name):
    # OMPL's budget is wall-clock: generous, so a loaded machine cannot fail a planner that
    # solves in well under a second when it has the cores (each stops at its first solution).
    planner = JointSpacePlanner(PANDA, box_world(BLOCK, margin_rad=PLANNER_MARGIN_RAD),
                                PlannerSettings(planner=name, seed=11, timeout_s=30.0))
    result = planner.plan(START, GOAL)
    assert result.planner == name and not result.straight_line
    assert dense_path_valid(result.waypoints_rad, box_world(BLOCK))


def test_the_three_headline_planners_are_offered():
    assert {"RRTConnect", "BITstar", "PRMstar", "RRTstar"} <= set(PLANNERS)


def test_planning_is_deterministic_for_a_seed():
    def run(seed):
        planner = JointSpacePlanner(PANDA, box_world(BLOCK), PlannerSettings(seed=seed))
        return planner.plan(START, GOAL).waypoints_rad

    first = run(5)
    run(6)  # an intervening plan must not change what seed 5 gives
    np.testing.assert_array_equal(first, run(5))
    assert not np.array_equal(first, run(6))


def test_fallback_via_home_when_the_direct_plan_fails():
    """A wall at q1 in (-0.2, 0.2) with a gap only high up, q2 in (0.8, 1.2), where home sits.

    The straight edge start->goal crosses the wall, so the direct route needs a planner search;
    its budget is zero (timeout 0 s), so that search returns without a path, deterministically.
    Home lies in the gap with straight, free edges to start and to goal, so the home legs need
    no search. That is Algorithm 1's case: the direct plan fails, the route via home succeeds.
    """
    wall = (((-0.2, 0.2), (-2.0, 0.8)), ((-0.2, 0.2), (1.2, 2.0)))
    home = with_q12(0.0, 1.0)
    start, goal = with_q12(-1.0, 0.6), with_q12(1.0, 0.6)
    planner = JointSpacePlanner(PANDA, box_world(*wall, margin_rad=PLANNER_MARGIN_RAD),
                                PlannerSettings(timeout_s=0.0, seed=3))
    with pytest.raises(PlanningFailure, match="no path within 0 s"):
        planner.plan(start, goal)
    result = plan_with_fallback(planner, start, goal, home)
    assert result.home_fallback and not result.straight_line
    np.testing.assert_array_equal(result.waypoints_rad, np.vstack([start, home, goal]))
    assert result.path_length_rad == pytest.approx(path_length_rad(result.waypoints_rad))
    assert dense_path_valid(result.waypoints_rad, box_world(*wall))


def test_fallback_not_used_when_the_direct_plan_succeeds():
    planner = JointSpacePlanner(PANDA, box_world(BLOCK), PlannerSettings(seed=0))
    result = plan_with_fallback(planner, START, GOAL, HOME)
    assert not result.home_fallback


def test_unreachable_goal_names_the_goal():
    planner = JointSpacePlanner(PANDA, box_world(BLOCK), PlannerSettings(seed=0))
    inside = with_q12(0.0, 0.0)
    with pytest.raises(PlanningFailure, match=r"^unreachable: goal configuration invalid"):
        plan_with_fallback(planner, START, inside, HOME)
    with pytest.raises(PlanningFailure, match=r"start configuration invalid"):
        planner.plan(inside, GOAL)


def test_unreachable_when_direct_and_home_routes_both_fail():
    # The goal is walled in (a closed ring of boxes): valid, but no route reaches it.
    ring = (((0.5, 1.5), (-0.5, -0.3)), ((0.5, 1.5), (0.3, 0.5)),
            ((0.5, 0.7), (-0.5, 0.5)), ((1.3, 1.5), (-0.5, 0.5)))
    planner = JointSpacePlanner(PANDA, box_world(*ring), PlannerSettings(timeout_s=0.05, seed=0))
    with pytest.raises(PlanningFailure, match=r"^unreachable: direct: .*; via home: "):
        plan_with_fallback(planner, START, with_q12(1.0, 0.0), HOME)


def test_configuration_outside_joint_limits_names_joint():
    planner = JointSpacePlanner(PANDA, box_world())
    bad = HOME.copy()
    bad[3] = 0.1  # joint 4 must stay below -0.0698 rad
    with pytest.raises(PlanningFailure, match=r"goal configuration outside joint limits: joint 4"):
        planner.plan(HOME, bad)


def test_unknown_planner_name_lists_the_choices():
    with pytest.raises(ValueError) as info:
        JointSpacePlanner(PANDA, box_world(), PlannerSettings(planner="RRTConect"))
    message = str(info.value)
    assert "'RRTConect'" in message
    for name in ("RRTConnect", "BITstar", "PRMstar"):
        assert name in message


def test_planner_names_match_case_insensitively():
    planner = JointSpacePlanner(PANDA, box_world(), PlannerSettings(planner="bitstar"))
    assert planner.planner_name == "BITstar"


def test_plan_result_is_immutable():
    w = np.vstack([START, GOAL])
    result = PlanResult(w, "RRTConnect", 0.0, path_length_rad(w), True, False)
    with pytest.raises(dataclasses.FrozenInstanceError):
        result.planner = "BITstar"
    with pytest.raises(ValueError):
        result.waypoints_rad[0, 0] = 1.0
    w[0, 0] = 42.0  # the result holds its own copy
    assert result.waypoints_rad[0, 0] == START[0]


def test_a_failing_validity_callable_raises_instead_of_crashing_ompl():
    def is_valid(q):
        if abs(q[0]) < 0.5 and abs(q[1]) > 0.3:
            raise RuntimeError("checker broke")
        return not (abs(q[0]) < 0.3 and abs(q[1]) < 0.3)

    planner = JointSpacePlanner(PANDA, is_valid, PlannerSettings(seed=0))
    with pytest.raises(RuntimeError, match="checker broke") as info:
        planner.plan(START, GOAL)
    notes = "".join(getattr(info.value, "__notes__", []))
    assert "raised inside an OMPL callback" in notes and "is_valid" in notes


def test_cli_style_use_prints_nothing_and_no_nanobind_leak_report():
    """OMPL's console chatter is silenced and no OMPL object survives to interpreter exit."""
    script = textwrap.dedent(f"""
        import numpy as np
        from raptar_twin.motion.joint_planner import (JointSpacePlanner, PlannerSettings,
                                                     plan_with_fallback)
        from raptar_twin.arm import PANDA
        def is_valid(q):
            return not (-0.3 < q[0] < 0.3 and -0.8 < q[1] < 1.2)
        planner = JointSpacePlanner(PANDA, is_valid, PlannerSettings(seed=0))
        home = np.array({HOME.tolist()!r})
        start, goal = home.copy(), home.copy()
        start[:2], goal[:2] = (-1.0, 0.0), (1.0, 0.0)
        result = plan_with_fallback(planner, start, goal, home)
        assert not result.straight_line
    """)
    proc = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True,
                          timeout=120)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout == ""
    assert "nanobind" not in proc.stderr and "Info:" not in proc.stderr, proc.stderr
    assert proc.stderr == ""
