"""Collision and clearance in the cell: allowed pairs, named contacts, home is free."""

from __future__ import annotations

import copy

import mujoco
import numpy as np
import pytest

from raptar_twin.arm import get_profile
from raptar_twin.cell.collision import CollisionChecker
from raptar_twin.cell.scene import Obstacle, Scene, nominal_scene, scene_config
from raptar_twin.geometry import make_transform, probe_pose, quat_wxyz_from_matrix
from raptar_twin.motion.ik import IKSolver
from raptar_twin.scenario.grid import sphere_centre_transform
from raptar_twin.arm import HOME_Q_RAD
from raptar_twin.scenario.loader import load_scenario
from raptar_twin.scenario.motion_spec import IKSpec

from ..conftest import scenario_path
from .collision_rules import free_by_pair_distances, reported_pairs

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
                            extra_allowed=[(a, b) for a in checker.geom_names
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


def _box_ahead_of_the_horn(rig, gap_m: float) -> Scene:
    base = nominal_scene(rig)
    _, T_probe = base.fk(HOME)
    half = 0.01
    centre = T_probe[:3, 3] + T_probe[:3, 2] * (half + gap_m)
    quat = tuple(quat_wxyz_from_matrix(T_probe[:3, :3]))
    return Scene(scene_config(rig, obstacles=(Obstacle("probe_target", (half,) * 3,
                                                       tuple(centre), quat),)))


def _measured_gap_m(scene: Scene) -> float:
    """Independent oracle: MuJoCo's exact horn-to-box distance on a fresh state."""
    data = mujoco.MjData(scene.model)
    data.qpos[scene.qpos_adr] = HOME
    mujoco.mj_forward(scene.model, data)
    return mujoco.mj_geomDistance(scene.model, data, scene.model.geom("panda/horn/flare").id,
                                  scene.model.geom("probe_target").id, 0.1, np.zeros(6))


@pytest.mark.parametrize("min_clearance_m", [0.001, 0.002, 0.004, 0.008])
def test_free_exactly_when_the_measured_gap_exceeds_the_clearance(table_scenario, min_clearance_m):
    """MuJoCo adds both geoms' margins; a wrong split between robot and environment margins
    would hide gaps between the smaller margin and the clearance."""
    for gap_m in (0.0005, 0.0015, 0.003, 0.005, 0.009):
        scene = _box_ahead_of_the_horn(table_scenario.rig, gap_m)
        measured = _measured_gap_m(scene)
        assert measured == pytest.approx(gap_m, abs=2e-4)
        assert CollisionChecker(scene, min_clearance_m).is_free(HOME) == (measured >= min_clearance_m), \
            (gap_m, min_clearance_m)


def test_allowed_pairs_are_explicit(checker):
    names = checker.geom_names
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
            assert c.geom_a in checker.geom_names and c.geom_b in checker.geom_names
        n_colliding += not report.free
    assert 0 < n_colliding < 200


def test_pair_thresholds_by_class(checker):
    """Environment pairs keep the scenario clearance, links keep 1 mm from each other, and the
    bracket's design gap to link6 is contact-only."""
    from raptar_twin.cell.collision import SELF_CLEARANCE_M

    m = checker.model
    thr = checker._threshold
    g = lambda name: m.geom(name).id  # noqa: E731
    assert thr[g("panda/bracket/arm"), g("panda/link6_c4")] == 0.0
    assert thr[g("panda/link2_c2"), g("panda/link5_c4")] == SELF_CLEARANCE_M
    assert thr[g("panda/horn/flare"), g("panda/link4_c0")] == SELF_CLEARANCE_M
    assert thr[g("panda/horn/flare"), g("dut/fixture")] == checker.min_clearance_m
    assert CollisionChecker(checker.scene, 0.0).self_clearance_m == 0.0  # pure contact check


def test_links_closer_than_the_self_clearance_are_not_free(checker):
    """Bisect from home towards a self-colliding configuration until two links are within the
    1 mm self clearance without touching: free for a contact-only check, not for the planner."""
    from raptar_twin.cell.collision import SELF_CLEARANCE_M

    contact_only = CollisionChecker(checker.scene, 0.0)
    prof = get_profile("panda")
    rng = np.random.default_rng(11)
    links = lambda c: c.geom_a.startswith("panda/link") and c.geom_b.startswith("panda/link")  # noqa: E731
    while True:
        q_bad = rng.uniform(prof.q_min_rad, prof.q_max_rad)
        contacts = contact_only.check(q_bad).contacts
        if contacts and all(links(c) for c in contacts):
            break
    lo, hi = 0.0, 1.0  # fraction of the way home -> q_bad: lo is free, hi collides
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        if contact_only.is_free(HOME + mid * (q_bad - HOME)):
            lo = mid
        else:
            hi = mid
        q = HOME + lo * (q_bad - HOME)
        gap = contact_only.check(q, clearance=True).min_distance_m
        if gap is not None and 0.0 < gap < 0.5 * SELF_CLEARANCE_M:
            break
    report = checker.check(q)
    assert contact_only.check(q).free and not report.free
    assert any(links(c) and 0.0 <= c.distance_m < SELF_CLEARANCE_M for c in report.contacts)


def test_rf_overhead_absorber_is_the_one_in_the_scene(table_scenario):
    """The RF model's overhead reflector and the collision scene's sheet are the same object."""
    from raptar_twin.cell.scene import TABLE_TOP_Z_M
    from raptar_twin.rf import RfConfig

    scene = nominal_scene(table_scenario.rig)
    sheet = scene.model.geom("absorbers/overhead_sheet")
    lower_face_z = float(scene._data.geom_xpos[sheet.id][2] - sheet.size[2])
    assert RfConfig().overhead_absorber_height_m == pytest.approx(lower_face_z - TABLE_TOP_Z_M,
                                                                  abs=1e-9)


def _dense_edge_free(checker, q_a, q_b, step_rad=np.radians(0.25)) -> bool:
    n = max(1, int(np.ceil(np.max(np.abs(q_b - q_a)) / step_rad)))
    return all(checker.is_free(q_a + s * (q_b - q_a)) for s in np.linspace(0.0, 1.0, n + 1))


@pytest.mark.parametrize("min_clearance_m", [0.0, 0.002])
def test_certified_edges_pass_the_dense_check_near_obstacles(min_clearance_m):
    """Conservative advancement never accepts an edge the 0.25 deg dense check rejects.

    Edges start at free configurations around home (the probe near the DUT on its riser, the
    arm near the table, links near links) and end up to 0.6 rad away in every joint, so many
    of them graze or cross an obstacle."""
    scenario = load_scenario(scenario_path("table4_5cm_10deg"))
    checker = CollisionChecker(nominal_scene(scenario.rig), min_clearance_m)
    home = np.array(scenario.robot.home_q_rad)
    lo, hi = checker.scene.q_min_rad, checker.scene.q_max_rad
    rng = np.random.default_rng(7)
    verdicts, dense_rejected, close_calls = [], 0, 0
    while len(verdicts) < 150:
        q_a = np.clip(home + rng.uniform(-0.8, 0.8, 7), lo, hi)
        if not checker.is_free(q_a):
            continue
        q_b = np.clip(q_a + rng.uniform(-0.6, 0.6, 7), lo, hi)
        verdict = checker.certify_edge(q_a, q_b)
        verdicts.append(verdict)
        if not _dense_edge_free(checker, q_a, q_b):
            dense_rejected += 1
            assert verdict is not True, (q_a.tolist(), q_b.tolist())
        elif verdict is True:
            states = q_a + np.linspace(0.0, 1.0, 9)[:, None] * (q_b - q_a)
            close_calls += min(checker.environment_distance_m(q) for q in states) < 0.03
    # The sample exercises every outcome: edges the dense check rejects (most refused outright),
    # and certified edges, some passing within 3 cm of the environment.
    assert dense_rejected >= 15 and verdicts.count(False) >= 10, (dense_rejected, verdicts)
    assert verdicts.count(True) >= 100 and close_calls >= 2, (close_calls, verdicts)


def test_certifier_rejects_an_edge_through_a_box_between_free_ends():
    """Both ends free, the middle inside a box: a certifier that only looked at the ends (or
    stepped too far) would accept it."""
    scenario = load_scenario(scenario_path("table4_8cm_20deg"))
    base = CollisionChecker(nominal_scene(scenario.rig), 0.002)
    q_a, q_b = HOME.copy(), HOME.copy()
    q_a[0] += 0.45
    q_b[0] -= 0.45
    mid = 0.5 * (q_a + q_b)
    probe_mid = base.scene.fk(mid)[1][:3, 3]
    scene = Scene(scene_config(scenario.rig, obstacles=(
        Obstacle("post", (0.01, 0.01, 0.01), tuple(probe_mid)),)))
    checker = CollisionChecker(scene, 0.002)
    assert checker.is_free(q_a) and checker.is_free(q_b) and not checker.is_free(mid)
    assert checker.certify_edge(q_a, q_b) is False
    assert base.certify_edge(q_a, q_b) is True  # without the post the same edge is certified


def test_tool_vs_link6_blocks_the_joint7_range_where_they_touch(checker):
    """Only joint 7 moves the tool against link6: an edge turning q7 into a touching range is
    refused even when it starts and ends where they are apart."""
    blocked = checker._advance.q7_blocked if checker._advance else checker._build_advance().q7_blocked
    assert len(blocked)
    q7_touch = 0.5 * (blocked[0, 0] + blocked[0, 1])
    q = HOME.copy()
    q[6] = q7_touch
    assert not CollisionChecker(checker.scene, 0.0).is_free(q)  # the table is not made up
    q_a, q_b = HOME.copy(), HOME.copy()
    q_a[6] = blocked[0, 0] - 0.3 if blocked[0, 0] - 0.3 > checker.scene.q_min_rad[6] \
        else blocked[0, 1] + 0.3
    q_b[6] = blocked[0, 1] + 0.3 if q_a[6] < blocked[0, 0] else blocked[0, 0] - 0.3
    assert checker.certify_edge(HOME, HOME + np.eye(7)[6] * 0.2) is True
    assert checker.certify_edge(q_a, q_b) is False


@pytest.mark.parametrize("min_clearance_m", [0.0, 0.002])
def test_is_free_is_the_pairwise_threshold_rule(table_scenario, min_clearance_m):
    """Uniform configurations, near home, and q7 swept at home (the bracket passes over the
    joint-7 housing, the one pair checked for contact only)."""
    checker = CollisionChecker(nominal_scene(table_scenario.rig), min_clearance_m)
    prof = get_profile("panda")
    rng = np.random.default_rng(11)
    qs = [*rng.uniform(prof.q_min_rad, prof.q_max_rad, (250, 7)),
          *np.clip(HOME + rng.uniform(-0.3, 0.3, (150, 7)), prof.q_min_rad, prof.q_max_rad)]
    for q7 in np.linspace(prof.q_min_rad[6], prof.q_max_rad[6], 150):
        qs.append(np.r_[HOME[:6], q7])
    verdicts = [checker.is_free(q) for q in qs]
    assert verdicts == [free_by_pair_distances(checker, q) for q in qs]
    assert 0.2 < np.mean(verdicts[:250]) < 0.8  # both outcomes are exercised
    assert not all(verdicts[400:]) and any(verdicts[400:])  # q7 crosses the housing


def test_the_advancement_model_reports_every_pair_the_checker_checks(table_scenario):
    """Within its margin the wide-margin copy reports exactly the pairs the checker's own rules
    generate (a copy with only the margins changed), but tool vs link6 (the q7 intervals' pair):
    a pair it missed would let an edge through that obstacle be certified."""
    checker = CollisionChecker(nominal_scene(table_scenario.rig), 0.002)
    adv = checker._advance or checker._build_advance()
    plain = copy.copy(checker.model)
    plain.geom_margin[:] = adv.model.geom_margin

    rng = np.random.default_rng(11)
    lo, hi = checker.scene.q_min_rad, checker.scene.q_max_rad
    tool = ("panda/horn/", "panda/mixer/", "panda/bracket/")

    def tool_link6(pair) -> bool:
        return (any(n.startswith(tool) for n in pair)
                and any(n.startswith("panda/link6") for n in pair))

    seen, skipped = set(), 0
    for _ in range(200):
        q = np.clip(HOME + rng.uniform(-1.0, 1.0, 7), lo, hi)
        pairs, expected = reported_pairs(checker, adv.model, q), reported_pairs(checker, plain, q)
        skipped += sum(map(tool_link6, expected))
        assert pairs == {p for p in expected if not tool_link6(p)}, q.tolist()
        seen |= pairs
    assert skipped > 0  # the bracket does pass over link6 in the sample

    def has(first, second):
        return any(any(a.startswith(first) for a in p) and any(b.startswith(second) for b in p)
                   for p in seen)

    # The pairs collision bits on the compiled model had lost: the tool near the robot's base
    # and near the absorbers.
    assert has(tool, "panda/link0") and has(tool, "absorbers/")
