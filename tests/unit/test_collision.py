"""Collision and clearance in the cell: allowed pairs, named contacts, home is free."""

from __future__ import annotations

import numpy as np
import pytest

from raptar_twin.collision import CollisionChecker
from raptar_twin.grid import sphere_centre_transform
from raptar_twin.geometry import make_transform, probe_pose, quat_wxyz_from_matrix
from raptar_twin.ik import IKSolver
from raptar_twin.robot_profile import get_profile
from raptar_twin.scenario import HOME_Q_RAD, IKSpec, load_scenario
from raptar_twin.scene import Obstacle, Scene, nominal_scene, scene_config

from ..conftest import scenario_path

HOME = np.array(HOME_Q_RAD)


@pytest.fixture(scope="module")
def table_scenario():
    return load_scenario(scenario_path("table4_4cm_15deg"))


@pytest.fixture(scope="module")
def checker(table_scenario):
    return CollisionChecker(nominal_scene(table_scenario.rig), min_clearance_m=0.002)


BRACKET_LINK6_DESIGN_GAP_M = 0.00075  # bracket arm over the joint-7 housing at home


def test_home_is_free_with_clearance(checker):
    report = checker.check(HOME, clearance=True)
    assert report.free and not report.contacts
    # The closest pair at home is the bracket's design gap above link6, not the environment.
    assert report.closest_pair == ("panda/link6_c4", "panda/bracket/arm")
    assert report.min_distance_m == pytest.approx(BRACKET_LINK6_DESIGN_GAP_M, abs=2e-4)
    assert checker.environment_distance_m(HOME) > 0.05


def _horn_into_dut_q(scenario, checker):
    """A configuration whose probe aperture sits 5 mm *inside* the DUT fixture top, looking down."""
    rig = scenario.rig
    T_centre = sphere_centre_transform(scenario)
    fixture_top_z = rig.dut_fixture_center_m[2] + 0.0525
    depth_m = (rig.sphere_centre_m[2] - fixture_top_z) + 0.005
    T_probe = probe_pose(T_centre, 0.0, 0.0, 0.0) @ make_transform(None, (0, 0, depth_m))
    free = CollisionChecker(checker.scene, 0.0,
                            extra_allowed=[(a, b) for a in checker.scene.geom_names
                                           for b in ("dut/fixture", "table/top",
                                                     "absorbers/table_sheet")
                                           if a and a != b])
    solver = IKSolver(free, get_profile("panda"), IKSpec(sigma_min=0.0), max_admissible=1)
    result = solver.solve(T_probe, HOME)
    assert result.best is not None, result.reason
    return np.array(result.best.q_rad)


def test_horn_pushed_into_dut_is_reported_naming_both_geoms(table_scenario, checker):
    q = _horn_into_dut_q(table_scenario, checker)
    report = checker.check(q)
    assert not report.free and report.penetrating
    pairs = {frozenset((c.geom_a, c.geom_b)) for c in report.contacts}
    assert frozenset(("panda/horn/flare", "dut/fixture")) in pairs
    assert "panda/horn/flare" in report.describe() and "dut/fixture" in report.describe()
    assert not checker.is_free(q)


def test_clearance_margin_flags_near_misses(table_scenario):
    """A box 1 mm from the horn: free at 0 clearance, violating at 2 mm clearance."""
    base = nominal_scene(table_scenario.rig)
    _, T_probe = base.fk(HOME)
    gap_m = 0.001
    half = 0.01
    centre = T_probe[:3, 3] + T_probe[:3, 2] * (half + gap_m)  # just ahead of the aperture
    assert abs(T_probe[2, 2] + 1.0) < 0.01, "home probe should look straight down"
    quat = tuple(quat_wxyz_from_matrix(T_probe[:3, :3]))  # square to the aperture plane
    ob = Obstacle("probe_target", (half, half, half), tuple(centre), quat)
    scene = Scene(scene_config(table_scenario.rig, obstacles=(ob,)))
    assert CollisionChecker(scene, 0.0).is_free(HOME)
    tight = CollisionChecker(scene, 0.002)
    report = tight.check(HOME)
    assert not report.free and not report.penetrating
    assert report.contacts[0].distance_m == pytest.approx(gap_m, abs=2e-4)
    assert {report.contacts[0].geom_a, report.contacts[0].geom_b} == {"panda/horn/flare", "probe_target"}
    assert tight.environment_distance_m(HOME) == pytest.approx(gap_m, abs=2e-4)


def test_allowed_pairs_are_explicit(checker):
    names = checker.scene.geom_names
    checked = {frozenset((names[a], names[b])) for a, b in checker.pairs}
    # Tool vs link6 is checked (MuJoCo's parent filter would have hidden it) ...
    link6 = [n for n in names if n.startswith("panda/link6")]
    assert any(frozenset(("panda/bracket/arm", g)) in checked for g in link6)
    # ... adjacent links, tool vs link7 (welded) and static-static pairs are not.
    link7 = [n for n in names if n.startswith("panda/link7")]
    assert not any(frozenset(("panda/horn/flare", g)) in checked for g in link7)
    assert frozenset(("table/top", "dut/fixture")) not in checked
    link3 = [n for n in names if n.startswith("panda/link3")]
    link4 = [n for n in names if n.startswith("panda/link4")]
    assert not any(frozenset((a, b)) in checked for a in link3 for b in link4)


def test_random_configurations_report_consistently(checker):
    """is_free agrees with check(); colliding configurations name real geoms."""
    rng = np.random.default_rng(3)
    prof = get_profile("panda")
    n_colliding = 0
    for _ in range(200):
        q = rng.uniform(prof.q_min_rad, prof.q_max_rad)
        report = checker.check(q)
        assert checker.is_free(q) == report.free
        for c in report.contacts:
            assert c.geom_a in checker.scene.geom_names and c.geom_b in checker.scene.geom_names
        n_colliding += not report.free
    assert 0 < n_colliding < 200
