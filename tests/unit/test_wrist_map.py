"""The wrist map: its verdicts are the exact pair rule, and the checker with it is the checker
without it."""

from __future__ import annotations

import copy

import numpy as np
import pytest

from raptar_twin.arm import get_profile
from raptar_twin.cell import wrist_map as wm
from raptar_twin.cell.collision import CollisionChecker, _always_unsure
from raptar_twin.cell.scene import Scene, nominal_scene, scene_config
from raptar_twin.arm import HOME_Q_RAD
from raptar_twin.scenario.loader import load_scenario

from ..conftest import scenario_path
from .collision_rules import free_by_pair_distances, reported_pairs

HOME = np.array(HOME_Q_RAD)
PROFILE = get_profile("panda")


@pytest.fixture(scope="module")
def scenario():
    return load_scenario(scenario_path("table4_5cm_10deg"))  # the riser rig


def _wrist_free_exactly(checker: CollisionChecker, q) -> bool:
    return free_by_pair_distances(checker, q, wm.wrist_pairs(checker))


def _cells_next_to_unsure(grid: wm.Grid, reach: int = 3) -> np.ndarray:
    """(i, j) of decided cells within ``reach`` cells of an undecided one: where a loose bound
    would show."""
    codes = np.frombuffer(bytes(grid.codes), dtype=np.uint8).reshape(grid.n6, grid.n7)
    unsure = codes == wm.UNSURE
    padded = np.pad(unsure, reach)
    near = np.zeros_like(unsure)
    for di in range(-reach, reach + 1) if grid.n6 > 1 else (0,):
        for dj in range(-reach, reach + 1):
            near |= padded[reach + di:reach + di + grid.n6, reach + dj:reach + dj + grid.n7]
    return np.argwhere(near & ~unsure)


@pytest.mark.parametrize("min_clearance_m", [0.0, 0.002])
def test_map_verdicts_are_the_exact_pair_rule(scenario, min_clearance_m):
    """Uniform and near-home configurations, and configurations in the decided cells that border
    undecided ones (for both grids): FREE exactly when every wrist pair keeps its threshold by
    exact distance, BLOCKED exactly when one does not."""
    checker = CollisionChecker(Scene(scene_config(scenario.rig)), min_clearance_m)
    wrist = wm.wrist_map(checker)
    wrist.fill_all()
    rng = np.random.default_rng(5)
    lo, hi = PROFILE.q_min_rad, PROFILE.q_max_rad
    uniform = rng.uniform(lo, hi, (500, 7))
    near_home = np.clip(HOME + rng.uniform(-0.3, 0.3, (100, 7)), lo, hi)
    border = []
    for grid in (wrist.link5, wrist.tool_link6):
        cells = _cells_next_to_unsure(grid)
        assert len(cells) >= 8  # both edges of each blocked q7 range at least
        for i, j in cells[rng.choice(len(cells), 250)]:
            q = rng.uniform(lo, hi)
            q[6] = grid.q7_lo_rad + (j + rng.uniform()) * grid.cell7_rad
            if grid is wrist.link5:
                q[5] = grid.q6_lo_rad + (i + rng.uniform()) * grid.cell6_rad
            if lo[5] <= q[5] <= hi[5] and lo[6] <= q[6] <= hi[6]:
                border.append(q)
    decided = 0
    for q in [*uniform, *near_home, *border]:
        verdict = wrist.verdict(q)
        if verdict != wm.UNSURE:
            decided += 1
            assert (verdict == wm.FREE) == _wrist_free_exactly(checker, q), q
    assert decided > 0.9 * (len(uniform) + len(near_home) + len(border))
    # The map decides nearly everything, both ways.
    verdicts = [wrist.verdict(q) for q in uniform]
    assert verdicts.count(wm.FREE) > 0.3 * len(uniform)
    assert verdicts.count(wm.BLOCKED) > 0.3 * len(uniform)
    assert verdicts.count(wm.UNSURE) < 0.05 * len(uniform)
    assert all(wrist.verdict(q) == wm.FREE for q in near_home)


@pytest.mark.parametrize("min_clearance_m", [0.0, 0.002])
def test_the_checker_with_the_map_is_the_checker_without_it(scenario, min_clearance_m):
    scene = nominal_scene(scenario.rig)
    with_map = CollisionChecker(scene, min_clearance_m)
    without = CollisionChecker(scene, min_clearance_m)
    without._wrist_verdict = _always_unsure  # every check through the full model
    rng = np.random.default_rng(8)
    lo, hi = PROFILE.q_min_rad, PROFILE.q_max_rad
    qs = [*rng.uniform(lo, hi, (3000, 7)),
          *np.clip(HOME + rng.uniform(-0.3, 0.3, (1000, 7)), lo, hi)]
    verdicts = [with_map.is_free(q) for q in qs]
    assert verdicts == [without.is_free(q) for q in qs]
    assert 0.2 < np.mean(verdicts[:3000]) < 0.8
    assert with_map._wrist_model is not None  # the map was used


def test_the_model_without_the_wrist_pairs_reports_every_other_pair(scenario):
    """With wide margins, the copy the checker uses behind a FREE verdict reports exactly the
    pairs the full model reports, less the wrist's: a pair it lost would go unchecked."""
    checker = CollisionChecker(nominal_scene(scenario.rig), 0.002)
    checker.is_free(HOME)
    names = checker.geom_names
    wrist = {frozenset((names[a], names[b])) for a, b in wm.wrist_pairs(checker)}
    reduced = copy.copy(checker._wrist_model)
    full = copy.copy(checker.model)
    reduced.geom_margin[:] = full.geom_margin[:] = 0.1

    rng = np.random.default_rng(3)
    seen_wrist = 0
    for q in rng.uniform(PROFILE.q_min_rad, PROFILE.q_max_rad, (200, 7)):
        full_pairs = reported_pairs(checker, full, q)
        assert reported_pairs(checker, reduced, q) == full_pairs - wrist
        seen_wrist += bool(full_pairs & wrist)
    assert seen_wrist > 100


def test_a_check_fills_only_the_map_cells_it_lands_in(scenario):
    """A scan near home pays for a few coarse cells, not the whole joint range."""
    checker = CollisionChecker(Scene(scene_config(scenario.rig)), 0.002)
    rng = np.random.default_rng(2)
    for q in np.clip(HOME + rng.uniform(-0.2, 0.2, (300, 7)), PROFILE.q_min_rad,
                     PROFILE.q_max_rad):
        checker.is_free(q)
    wrist = wm.wrist_map(checker)
    assert 0.0 < wrist.link5.filled_fraction() < 0.05
    assert 0.0 < wrist.tool_link6.filled_fraction() < 0.15


def test_checkers_share_a_map_per_scene_and_thresholds(scenario):
    scene = Scene(scene_config(scenario.rig))
    a, b = CollisionChecker(scene, 0.002), CollisionChecker(scene, 0.002)
    assert wm.wrist_map(a) is wm.wrist_map(b)
    assert wm.wrist_map(CollisionChecker(scene, 0.0)) is not wm.wrist_map(a)


def test_allowed_extra_pairs_turn_the_map_off(scenario):
    checker = CollisionChecker(nominal_scene(scenario.rig), 0.002,
                               extra_allowed=[("panda/link6_c4", "panda/bracket/arm")])
    assert wm.wrist_map(checker) is None
    assert checker.is_free(HOME)
    assert checker._wrist_model is None


def test_an_edge_whose_span_is_free_keeps_the_wrist_pairs_apart(scenario):
    """``span_free`` lets the certifier leave the wrist's pairs out of a whole edge: every state
    of such an edge, densely sampled, keeps them beyond their thresholds by exact distance."""
    checker = CollisionChecker(nominal_scene(scenario.rig), 0.002)
    wrist = wm.wrist_map(checker)
    rng = np.random.default_rng(4)
    lo, hi = PROFILE.q_min_rad, PROFILE.q_max_rad
    free_edges = refused = 0
    for _ in range(300):
        q_a = rng.uniform(lo, hi)
        q_b = np.clip(q_a + rng.uniform(-0.4, 0.4, 7), lo, hi)
        if not wrist.span_free(q_a, q_b):
            refused += 1
            continue
        free_edges += 1
        for t in np.linspace(0.0, 1.0, 41):
            assert _wrist_free_exactly(checker, q_a + t * (q_b - q_a))
    assert free_edges > 50 and refused > 50
    # An edge whose end is blocked is never free.
    q_blocked = next(q for q in rng.uniform(lo, hi, (200, 7))
                     if wrist.verdict(q) == wm.BLOCKED)
    assert not wrist.span_free(HOME, q_blocked)
