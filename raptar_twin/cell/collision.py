"""Collision and clearance of a joint configuration in the cell.

Two speeds:

* :meth:`CollisionChecker.is_free` — the planner's validity check. Geom margins make MuJoCo's
  own broad/narrow phase report every pair closer than its class's threshold as a contact, and a
  configuration is free when no contact is closer than its pair's threshold:
  robot or tool vs the environment (table, DUT, riser, absorbers): ``min_clearance_m``;
  link vs link, and tool vs links 0-5: ``self_clearance_m`` (1 mm by default) — the planner's
  discrete edge check and the arm's tracking error need that margin, or a link can graze another
  between two checked states (seen once in a physics run: link2 vs link5);
  tool vs link6: contact only — the lab's bracket sits 0.75 mm above the joint-7 housing by
  design, so any margin there would forbid the home configuration itself.
* :meth:`CollisionChecker.check` — the same query, but names the geoms in contact and, with
  ``clearance=True``, the exact minimum distance over all checked pairs (``mj_geomDistance``).

Allowed pairs (never checked): adjacent links (MJCF excludes in ``scene.py``), geoms welded to
the same body (the bracket, mixer and horn ride on the flange, welded to link7), and static
fixtures among themselves. ``extra_allowed`` adds more by geom name.
"""

from __future__ import annotations

import copy
from collections.abc import Iterable
from dataclasses import dataclass

import mujoco
import numpy as np

from raptar_twin.cell.scene import Scene

SELF_CLEARANCE_M = 0.001  # link-link (and tool vs links 0-5) margin, see the module doc


@dataclass(frozen=True)
class Contact:
    geom_a: str
    geom_b: str
    distance_m: float  # negative: penetration


@dataclass(frozen=True)
class CollisionReport:
    free: bool  # no pair closer than its threshold (see the module doc)
    penetrating: bool  # some pair actually overlaps (distance < 0)
    contacts: tuple[Contact, ...]
    min_distance_m: float | None = None  # over all checked pairs (only with clearance=True)
    closest_pair: tuple[str, str] | None = None

    def describe(self) -> str:
        if not self.contacts:
            return "collision-free"
        worst = min(self.contacts, key=lambda c: c.distance_m)
        return f"{worst.geom_a} <-> {worst.geom_b} at {worst.distance_m * 1000:.1f} mm"


class CollisionChecker:
    """Collision queries on a private copy of a scene's model (margins are set per checker)."""

    def __init__(self, scene: Scene, min_clearance_m: float = 0.0,
                 extra_allowed: Iterable[tuple[str, str]] = (),
                 self_clearance_m: float | None = None) -> None:
        self.scene = scene
        self.min_clearance_m = float(min_clearance_m)
        self.self_clearance_m = (min(SELF_CLEARANCE_M, self.min_clearance_m)
                                 if self_clearance_m is None else float(self_clearance_m))
        self.model = copy.copy(scene.model)
        m = self.model
        names = scene.geom_names
        collidable = (m.geom_contype != 0) | (m.geom_conaffinity != 0)
        static = m.body_weldid[m.geom_bodyid] == 0
        robot = np.array([n.startswith("panda/") for n in names])
        tool = robot & ~np.array([n.startswith("panda/link") for n in names])
        link6 = np.array([n.startswith("panda/link6") for n in names])
        self.environment = collidable & static & ~robot
        m.geom_margin[:] = 0.0
        m.geom_margin[collidable & robot] = self.self_clearance_m
        m.geom_margin[self.environment] = max(self.min_clearance_m, self.self_clearance_m)
        m.geom_gap[:] = 0.0
        # Per-pair threshold: a generated contact counts when its distance is below this.
        thr = np.full((m.ngeom, m.ngeom), self.self_clearance_m)
        thr[self.environment, :] = self.min_clearance_m
        thr[:, self.environment] = self.min_clearance_m
        thr[np.ix_(tool, link6)] = 0.0
        thr[np.ix_(link6, tool)] = 0.0
        self._threshold = thr
        self.data = mujoco.MjData(m)
        self._qadr = scene.qpos_adr
        # MuJoCo excludes body pairs only; extra geom pairs are filtered from the contacts.
        self._extra_allowed = {frozenset((m.geom(a).id, m.geom(b).id)) for a, b in extra_allowed}
        self.pairs = self._checked_pairs()
        self.environment_pairs = tuple((a, b) for a, b in self.pairs
                                       if self.environment[a] or self.environment[b])
        self._fromto = np.zeros(6)

    def _checked_pairs(self) -> tuple[tuple[int, int], ...]:
        """Geom pairs MuJoCo's filters let through (mirrors mj_collision's rules)."""
        m = self.model
        excluded = {frozenset((int(b1), int(b2))) for b1, b2 in
                    ((m.exclude_signature[i] >> 16, m.exclude_signature[i] & 0xFFFF)
                     for i in range(m.nexclude))}
        weld = m.body_weldid
        pairs = []
        for a in range(m.ngeom):
            for b in range(a + 1, m.ngeom):
                ba, bb = m.geom_bodyid[a], m.geom_bodyid[b]
                if weld[ba] == weld[bb]:
                    continue  # same rigid body (includes static vs static: both welded to world)
                if not ((m.geom_contype[a] & m.geom_conaffinity[b]) or
                        (m.geom_contype[b] & m.geom_conaffinity[a])):
                    continue
                if frozenset((int(ba), int(bb))) in excluded:  # MJCF excludes name bodies
                    continue
                if frozenset((a, b)) in self._extra_allowed:
                    continue
                pairs.append((a, b))
        return tuple(pairs)

    def _collide(self, q_rad) -> None:
        d = self.data
        d.qpos[self._qadr] = q_rad
        mujoco.mj_kinematics(self.model, d)
        mujoco.mj_collision(self.model, d)

    def _contacts(self) -> list[tuple[int, int, float]]:
        d = self.data
        out = []
        for i in range(d.ncon):
            c = d.contact[i]
            g1, g2 = int(c.geom1), int(c.geom2)
            if self._extra_allowed and frozenset((g1, g2)) in self._extra_allowed:
                continue
            if c.dist < self._threshold[g1, g2]:
                out.append((g1, g2, float(c.dist)))
        return out

    def is_free(self, q_rad) -> bool:
        """True when every checked pair is farther apart than its threshold (module doc)."""
        self._collide(q_rad)
        if self.data.ncon == 0:
            return True
        return not self._contacts()

    def check(self, q_rad, clearance: bool = False, distmax_m: float = 0.2) -> CollisionReport:
        self._collide(q_rad)
        names = self.scene.geom_names
        contacts = tuple(sorted((Contact(names[a], names[b], dist)
                                 for a, b, dist in self._contacts()),
                                key=lambda c: c.distance_m))
        min_dist, pair = None, None
        if clearance:
            min_dist, pair = self.min_distance(distmax_m)
        return CollisionReport(
            free=not contacts,
            penetrating=any(c.distance_m < 0 for c in contacts),
            contacts=contacts,
            min_distance_m=min_dist,
            closest_pair=pair,
        )

    def min_distance(self, distmax_m: float = 0.2, pairs=None) -> tuple[float, tuple[str, str] | None]:
        """Exact smallest distance over checked pairs at the current state (capped at distmax)."""
        m, d = self.model, self.data
        best, best_pair = distmax_m, None
        for a, b in self.pairs if pairs is None else pairs:
            dist = mujoco.mj_geomDistance(m, d, a, b, best, self._fromto)
            if dist < best:
                best, best_pair = dist, (a, b)
        names = self.scene.geom_names
        return best, (None if best_pair is None else (names[best_pair[0]], names[best_pair[1]]))

    def clearance_m(self, q_rad, distmax_m: float = 0.2) -> float:
        self._collide(q_rad)
        return self.min_distance(distmax_m)[0]

    def environment_distance_m(self, q_rad, distmax_m: float = 0.2) -> float:
        """Smallest distance of the robot and tool to the environment (what the clearance guards)."""
        self._collide(q_rad)
        return self.min_distance(distmax_m, self.environment_pairs)[0]


def check_cell_geometry(scenario) -> None:
    """Refuse, as input errors naming the object, a cell the robot cannot start in: a scenario
    object (as-built-only ones included) or the DUT within ``ik.min_clearance_m`` of the robot
    or its tool at the home pose, or a mesh MuJoCo cannot compile. Called before a plan or a run
    touches anything."""
    from raptar_twin.cell.scene import compiled_scene, scene_config
    from raptar_twin.errors import ScenarioError

    rig = scenario.rig
    if not rig.objects and rig.dut == type(rig.dut)():
        return  # the lab's own cell: nothing the scenario added
    try:
        scene = compiled_scene(scene_config(rig, as_built=True))
    except ValueError as exc:  # MuJoCo's compiler: e.g. a degenerate mesh hull
        first = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
        raise ScenarioError(scenario.source, "rig", f"the cell does not compile: {first}") from None
    checker = CollisionChecker(scene, scenario.ik.min_clearance_m)
    report = checker.check(np.asarray(scenario.robot.home_q_rad, dtype=float))
    fields = {o.geom_name: (f"rig.objects[{i}]", f"object {o.name!r}")
              for i, o in enumerate(rig.objects)}
    fields["dut/fixture"] = ("rig.dut", "the DUT body")
    for c in report.contacts:
        for mine, other in ((c.geom_a, c.geom_b), (c.geom_b, c.geom_a)):
            if mine in fields and other.startswith("panda/"):
                field, what = fields[mine]
                how = (f"intersects {other} by {-c.distance_m * 1000:.1f} mm"
                       if c.distance_m < 0 else f"is {c.distance_m * 1000:.1f} mm from {other}")
                raise ScenarioError(scenario.source, field,
                                    f"{what} {how} with the robot at home (needs "
                                    f"{scenario.ik.min_clearance_m * 1000:g} mm clearance); "
                                    "move it clear of the arm's home pose")
