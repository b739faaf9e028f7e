"""Collision and clearance of a joint configuration, and of a straight edge, in the cell.

Three queries:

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
* :meth:`CollisionChecker.certify_edge` — a whole straight joint-space edge by conservative
  advancement: at a checked state every pair within ``ADVANCE_MARGIN_M`` is reported with its
  distance (a second model copy whose geom margins are that wide), and no point of a geom can
  move farther than sum_k |dq_k| * lever_k (lever_k: an upper bound, over all configurations, of
  the distance from joint k's axis to any point of the geom; for a link pair only the joints
  between the two links count). The next state is as far along the edge as every pair's slack
  (distance minus threshold) allows, so every state of a certified edge, not only the checked
  ones, keeps every pair beyond its threshold. Tool vs link6 has zero slack by design and moves
  only with joint 7, so it is checked instead against the q7 intervals where the two may touch,
  found once per checker by the same advancement over q7 alone (the edge's q7 range must miss
  them all). Advancing towards a contact only approaches it, so a pair within
  ``ADVANCE_TOUCH_M`` of its threshold refuses the edge, and a long edge first has three states
  checked plainly (most blocked edges are refused there at once); pairs grazing just outside
  the threshold make the steps shrink, and past a check budget the result is None (undecided)
  and the caller falls back to its discrete check.

Both queries first ask the scene's wrist map (:mod:`raptar_twin.cell.wrist_map`) about the pairs
among link5, link6, link7 and the tool, whose relative pose depends on q6 and q7 alone: a
configuration in a BLOCKED cell is not free without asking MuJoCo, one in a FREE cell is checked
on a model copy without those body pairs, and an edge whose (q6, q7) box is all FREE cells is
advanced on such a copy (no q7 intervals needed); anything else goes the plain way.

Allowed pairs (never checked): adjacent links (MJCF excludes in ``scene.py``), geoms welded to
the same body (the bracket, mixer and horn ride on the flange, welded to link7), and static
fixtures among themselves. ``extra_allowed`` adds more by geom name.
"""

from __future__ import annotations

import copy
import math
from collections.abc import Iterable
from dataclasses import dataclass

import mujoco
import numpy as np

from raptar_twin.cell.levers import geom_levers
from raptar_twin.cell.scene import Scene
from raptar_twin.cell.wrist_map import BLOCKED, FREE, UNSURE, wrist_map

SELF_CLEARANCE_M = 0.001  # link-link (and tool vs links 0-5) margin, see the module doc
# Conservative advancement (module doc): pairs farther apart than this are not reported, so their
# slack is taken as this minus their threshold. Wider: longer steps but more reported pairs.
ADVANCE_MARGIN_M = 0.15
# Advancement towards a contact only ever approaches it (each step stops where the slack could
# be used up), so a pair this close to its threshold counts as touching: the edge is refused
# (0.1 mm stricter than the threshold, never looser).
ADVANCE_TOUCH_M = 1e-4
# Undecided after this many checks, or three per degree of the largest joint move if that is
# more: past it the steps have shrunk at a grazing pair and the discrete check is cheaper.
ADVANCE_MIN_BUDGET = 32
ADVANCE_BUDGET_PER_RAD = 3.0 / math.radians(1.0)
# Edges longer than this (max joint) first have these states checked plainly: a blocked edge is
# refused by them at once (advancing towards an obstacle only approaches it).
ADVANCE_PRECHECK_MIN_RAD = math.radians(4.0)
ADVANCE_PRECHECK_T = (0.5, 0.25, 0.75)
# Where a close pair makes the steps shorter than a tenth of this joint move, the state this far
# ahead is checked too (the discrete check's grid step).
ADVANCE_LOOKAHEAD_RAD = math.radians(1.0)
# Tool vs link6 over q7 (module doc): closer than this counts as touching, a touching q7 blocks
# this much, and the pair is reported up to this distance.
Q7_CONTACT_M = 1e-5
Q7_BLOCK_STEP_RAD = math.radians(0.05)
Q7_REPORT_MARGIN_M = 0.02
_array_min = np.minimum.reduce  # ndarray.min's Python wrapper costs more than the reduction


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
        # The cell's collision geometry only (no visual-only geoms: less kinematics per check);
        # its geom ids differ from the scene model's, so names come from here.
        self.model = copy.copy(scene.collision_model)
        m = self.model
        self.geom_names = names = scene.collision_geom_names
        collidable = (m.geom_contype != 0) | (m.geom_conaffinity != 0)
        static = m.body_weldid[m.geom_bodyid] == 0
        robot = np.array([n.startswith("panda/") for n in names])
        tool = robot & ~np.array([n.startswith("panda/link") for n in names])
        link6 = np.array([n.startswith("panda/link6") for n in names])
        self.environment = collidable & static & ~robot
        m.geom_margin[:] = 0.0
        # MuJoCo reports a pair within the sum of its geoms' margins (checked against each
        # pair's threshold below), so every margin sum must reach the threshold. The tool and
        # link6 carry none: any pair with one of them meets a geom with its own margin, except
        # tool vs link6, whose threshold is 0 (the design gap at home then yields no contact).
        m.geom_margin[collidable & robot & ~tool & ~link6] = self.self_clearance_m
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
        self._q_view = _qpos_view(self.data, self._qadr)
        # MuJoCo excludes body pairs only; extra geom pairs are filtered from the contacts.
        self._extra_allowed = {frozenset((m.geom(a).id, m.geom(b).id)) for a, b in extra_allowed}
        self.pairs = self._checked_pairs()
        self.environment_pairs = tuple((a, b) for a, b in self.pairs
                                       if self.environment[a] or self.environment[b])
        self._fromto = np.zeros(6)
        self._tool, self._link6 = tool, link6
        self._advance = None  # built on the first certify_edge (most checkers never need it)
        # The wrist map and a model without its pairs, set up on the first is_free.
        self._wrist_verdict = self._set_up_wrist
        self._wrist = self._wrist_model = self._wrist_data = self._wrist_q_view = None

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
        self._q_view[:] = q_rad
        mujoco.mj_kinematics(self.model, self.data)
        mujoco.mj_collision(self.model, self.data)

    def _contacts(self) -> list[tuple[int, int, float]]:
        d = self.data
        n = d.ncon
        if not n:
            return []
        geom, dist = d.contact.geom[:n], d.contact.dist[:n]
        hit = np.flatnonzero(dist < self._threshold[geom[:, 0], geom[:, 1]])
        return [(int(geom[i, 0]), int(geom[i, 1]), float(dist[i])) for i in hit
                if not (self._extra_allowed
                        and frozenset((int(geom[i, 0]), int(geom[i, 1]))) in self._extra_allowed)]

    def is_free(self, q_rad) -> bool:
        """True when every checked pair is farther apart than its threshold (module doc)."""
        # The planner's inner loop: every Python call here costs a visible share of the check.
        verdict = self._wrist_verdict(q_rad)
        if verdict == BLOCKED:
            return False
        if verdict == FREE:  # the wrist's pairs are apart: MuJoCo checks the others
            m, d, q_view = self._wrist_model, self._wrist_data, self._wrist_q_view
        else:
            m, d, q_view = self.model, self.data, self._q_view
        q_view[:] = q_rad
        mujoco.mj_kinematics(m, d)
        mujoco.mj_collision(m, d)
        n = d.ncon
        if n == 0:
            return True
        if self._extra_allowed:
            return not self._contacts()
        contact = d.contact  # its arrays hold the ncon contacts
        dist = contact.dist
        if _array_min(dist) < 0.0:  # a penetration is below every pair's threshold (all >= 0)
            return False
        geom = contact.geom
        return not (dist < self._threshold[geom[:, 0], geom[:, 1]]).any()

    def _set_up_wrist(self, q_rad) -> int:
        """First is_free: the scene's wrist map for these thresholds, and this checker's copy of
        the model without the wrist's pairs (the same margins); UNSURE for good without a map."""
        wrist = wrist_map(self)
        if wrist is None:
            self._wrist_verdict = _always_unsure
            return UNSURE
        self._wrist_model, self._wrist_data, self._wrist_q_view = _copy_excluding(
            self, wrist.body_pairs, like=self.model)
        self._wrist, self._wrist_verdict = wrist, wrist.verdict
        return wrist.verdict(q_rad)

    # ---- whole edges: conservative advancement -------------------------------------------

    def certify_edge(self, q_a, q_b) -> bool | None:
        """True: every state of the straight edge q_a -> q_b keeps every checked pair beyond its
        threshold (tool vs link6: the q7 intervals); False: a visited state has a pair within
        ``ADVANCE_TOUCH_M`` of its threshold (or q7 crosses a touching interval); None:
        undecided within the check budget (grazing pairs), see the module doc."""
        adv = self._advance or self._build_advance()
        q_a = np.asarray(q_a, dtype=float)
        q_b = np.asarray(q_b, dtype=float)
        dq = q_b - q_a
        if self._wrist_verdict == self._set_up_wrist:
            self._set_up_wrist(q_a)
        # The wrist map certifies the wrist's pairs over the whole edge when its (q6, q7) span
        # lies in FREE cells: then the advancement leaves them out (fewer close pairs).
        wrist_free = self._wrist is not None and self._wrist.span_free(q_a, q_b)
        if not wrist_free and not adv.q7_span_free(q_a[6], q_b[6]):
            return False
        abs_dq = np.abs(dq)
        rate_any = float(np.max(adv.lever @ abs_dq))  # fastest point of any geom, m per unit t
        if rate_any == 0.0:
            return self.is_free(q_a)
        span = float(np.max(abs_dq))
        if span > ADVANCE_PRECHECK_MIN_RAD:
            # An edge through an obstacle usually has a state inside it at a coarse probe, found
            # here by the plain check instead of by advancing ever more slowly towards it.
            for t in ADVANCE_PRECHECK_T:
                if not self.is_free(q_a + t * dq):
                    return False
        cell = adv.without_wrist(self) if wrist_free else (adv.model, adv.data, adv.q_view)
        walk = _EdgeWalk(adv, cell, q_a, dq, rate_any)
        return walk.certify(ADVANCE_LOOKAHEAD_RAD / span,  # one discrete grid step, in t
                            max(ADVANCE_MIN_BUDGET, int(ADVANCE_BUDGET_PER_RAD * span)))

    def _build_advance(self) -> _Advance:
        self._advance = _Advance(self)
        return self._advance

    def check(self, q_rad, clearance: bool = False, distmax_m: float = 0.2) -> CollisionReport:
        self._collide(q_rad)
        names = self.geom_names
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
        names = self.geom_names
        return best, (None if best_pair is None else (names[best_pair[0]], names[best_pair[1]]))

    def clearance_m(self, q_rad, distmax_m: float = 0.2) -> float:
        self._collide(q_rad)
        return self.min_distance(distmax_m)[0]

    def environment_distance_m(self, q_rad, distmax_m: float = 0.2) -> float:
        """Smallest distance of the robot and tool to the environment (what the clearance guards)."""
        self._collide(q_rad)
        return self.min_distance(distmax_m, self.environment_pairs)[0]


def _always_unsure(q_rad) -> int:
    return UNSURE


def _copy_excluding(checker: CollisionChecker, body_pairs, like: mujoco.MjModel):
    """(model, data, qpos view): the scene's collision model with these body pairs excluded as
    well, carrying the margins and gaps of ``like`` (a model with the same geoms)."""
    m = copy.copy(checker.scene.collision_model_excluding(body_pairs))
    m.geom_margin[:] = like.geom_margin
    m.geom_gap[:] = like.geom_gap
    d = mujoco.MjData(m)
    return m, d, _qpos_view(d, checker._qadr)


def _qpos_view(data: mujoco.MjData, adr: np.ndarray) -> np.ndarray:
    """The arm's qpos entries as a live view when contiguous (the compiled cell), else a
    writable stand-in that copies through on assignment."""
    a = int(adr[0])
    if np.array_equal(adr, np.arange(a, a + len(adr))):
        return data.qpos[a:a + len(adr)]
    return _Scatter(data.qpos, adr)


class _EdgeWalk:
    """Conservative advancement along one straight edge q_a + t * dq, t in [0, 1]: each checked
    state certifies a step in t from its pairs' slack and how fast they may approach."""

    def __init__(self, adv: _Advance, cell, q_a: np.ndarray, dq: np.ndarray,
                 rate_any: float) -> None:
        self.m, self.d, self.q_view = cell
        self.q_a, self.dq, self.abs_dq = q_a, dq, np.abs(dq)
        # Per reported pair (flat index a * ngeom + b): how fast the two may approach (m per
        # unit t); a tiny floor keeps pairs that cannot approach (rate 0) out of the step
        # without a division by zero.
        self.lever_pair, self.thr, self.stride = (adv.lever_pair_flat, adv.threshold_flat,
                                                  adv.geom_stride)
        # The step any unreported pair (farther than ADVANCE_MARGIN_M) allows; no pair's rate
        # exceeds rate_any, so a reported pair farther than that would never bind either.
        self.far = (ADVANCE_MARGIN_M - adv.max_threshold) / rate_any

    def radius(self, t: float) -> float | None:
        """Certified |dt| around state t (both ways), None when a pair touches there."""
        m, d = self.m, self.d
        self.q_view[:] = self.q_a + t * self.dq
        mujoco.mj_kinematics(m, d)
        mujoco.mj_collision(m, d)
        if not d.ncon:
            return self.far
        contact = d.contact  # its arrays hold the ncon contacts
        pair = contact.geom @ self.stride
        slack = contact.dist - self.thr[pair]
        if _array_min(slack) <= ADVANCE_TOUCH_M:
            return None
        rate = self.lever_pair[pair] @ self.abs_dq + 1e-300
        return min(self.far, float(_array_min(slack / rate)))

    def certify(self, look: float, budget: int) -> bool | None:
        """True: the whole edge certified; False: a touching state; None: out of ``budget``."""
        t, r = 0.0, self.radius(0.0)
        checks = 1
        while r is not None and t + r < 1.0:
            if checks >= budget:
                return None
            if r < 0.1 * look:
                # Crawling (a pair closing in): look one grid step ahead; a touching state there
                # refuses the edge at once, a free one may certify the whole gap back to here.
                t_ahead = min(1.0, t + look)
                r_ahead = self.radius(t_ahead)
                checks += 1
                if r_ahead is None:
                    return False
                if t_ahead - r_ahead <= t + r:
                    t, r = t_ahead, r_ahead
                    continue
            t += r
            r = self.radius(t)
            checks += 1
        return r is not None


class _Scatter:
    """``view[:] = q`` for non-contiguous addresses."""

    def __init__(self, buffer: np.ndarray, adr: np.ndarray) -> None:
        self._buffer, self._adr = buffer, adr

    def __setitem__(self, key, value) -> None:
        self._buffer[self._adr[key]] = value


class _Advance:
    """What conservative advancement needs beyond the checker: a wide-margin model copy, the
    geom levers per joint, the pairs it must not use and the tool-vs-link6 table over q7."""

    def __init__(self, checker: CollisionChecker) -> None:
        m0 = checker.model
        tool, link6 = checker._tool, checker._link6
        # Tool vs link6 (zero slack by design) goes through the q7 intervals instead, so this
        # copy is compiled with those body pairs excluded (the same geoms, in the same order).
        # Not collision bits set on the compiled model: MuJoCo's broad phase first filters body
        # pairs by the per-body OR of the geoms' bits compiled into body_contype /
        # body_conaffinity, so geom bits changed afterwards (tool 4/4, link6 2/2, the rest 1/7)
        # dropped tool vs link0, link1 and the absorbers, and link6 vs link0, even in
        # penetration (none is missing once the body bits are recomputed as well).
        link6_bodies, tool_bodies = ({m0.body(int(b)).name for b in m0.geom_bodyid[mask]}
                                     for mask in (link6, tool))
        self.model = m = copy.copy(checker.scene.collision_model_excluding(
            [(a, b) for a in link6_bodies for b in tool_bodies]))
        collidable = (m.geom_contype != 0) | (m.geom_conaffinity != 0)
        m.geom_margin[:] = 0.0
        m.geom_gap[:] = 0.0
        # A pair is reported within the sum of its geoms' margins: half each reports every pair
        # within ADVANCE_MARGIN_M and no farther one (those never bind a step: see radius()).
        m.geom_margin[collidable] = ADVANCE_MARGIN_M / 2.0
        self.data = mujoco.MjData(m)
        self.q_view = _qpos_view(self.data, checker._qadr)
        self._without_wrist = None
        # Allowed extra pairs never limit the step (infinite slack).
        thr = checker._threshold.copy()
        for pair in checker._extra_allowed:
            a, b = tuple(pair) if len(pair) == 2 else (next(iter(pair)),) * 2
            thr[a, b] = thr[b, a] = -np.inf
        thr[np.ix_(tool, link6)] = thr[np.ix_(link6, tool)] = -np.inf
        self.threshold = thr
        finite = np.isfinite(thr)
        self.max_threshold = float(np.max(thr[finite])) if finite.any() else 0.0
        self.lever, chain_len = geom_levers(m, checker.scene.joint_ids)
        # A link pair's relative motion: only the joints the distal geom has beyond the proximal
        # geom's chain (a serial arm: chains are prefixes of one another).
        n_joints = self.lever.shape[1]
        k = np.arange(n_joints)
        lo = np.minimum.outer(chain_len, chain_len)
        distal = np.where((chain_len[:, None] >= chain_len[None, :]),
                          np.arange(m.ngeom)[:, None], np.arange(m.ngeom)[None, :])
        self.lever_pair = np.where(k[None, None, :] >= lo[:, :, None],
                                   self.lever[distal], 0.0)
        # The same tables indexed by the flat pair index geom_a * ngeom + geom_b (one gather
        # per check instead of two-axis fancy indexing).
        self.geom_stride = np.array([m.ngeom, 1])
        self.lever_pair_flat = self.lever_pair.reshape(m.ngeom * m.ngeom, n_joints)
        self.threshold_flat = self.threshold.ravel()
        tool_lever = float(self.lever[tool, 6].max()) if tool.any() else 0.0
        self.q7_blocked = (_tool_link6_blocked(checker, tool, link6, tool_lever,
                                               float(checker.scene.q_min_rad[6]),
                                               float(checker.scene.q_max_rad[6]))
                           if tool.any() and link6.any() and tool_lever > 0.0
                           else np.zeros((0, 2)))

    def without_wrist(self, checker: CollisionChecker):
        """(model, data, qpos view): this model with the wrist map's pairs excluded as well."""
        if self._without_wrist is None:
            self._without_wrist = _copy_excluding(checker, checker._wrist.body_pairs,
                                                  like=self.model)
        return self._without_wrist

    def q7_span_free(self, q7_a: float, q7_b: float) -> bool:
        """No q7 between the two (inclusive) where tool vs link6 may touch."""
        lo, hi = min(q7_a, q7_b), max(q7_a, q7_b)
        b = self.q7_blocked
        return not np.any((b[:, 0] <= hi) & (b[:, 1] >= lo))


def _tool_link6_blocked(checker: CollisionChecker, tool, link6, lever_m: float, q7_lo: float,
                        q7_hi: float) -> np.ndarray:
    """Intervals of q7 (K, 2) where tool vs link6 may touch; everywhere else they are apart.

    Their relative pose depends on q7 alone. Walking q7 up from its lower limit, the distance d
    at a state certifies the next d / lever rad (no tool point moves faster than ``lever_m`` per
    rad of joint 7); where d is below ``Q7_CONTACT_M`` the next ``Q7_BLOCK_STEP_RAD`` is
    blocked (more inside a penetration). Distances come from a model copy where only those geoms collide, with margins wide
    enough to report the pair at every q7."""
    m = copy.copy(checker.model)
    keep = tool | link6
    m.geom_contype[~keep] = 0
    m.geom_conaffinity[~keep] = 0
    m.geom_margin[keep] = Q7_REPORT_MARGIN_M
    d = mujoco.MjData(m)
    qadr = checker._qadr
    q = np.clip(np.zeros(len(qadr)), checker.scene.q_min_rad, checker.scene.q_max_rad)
    blocked: list[list[float]] = []
    q7 = q7_lo
    while q7 < q7_hi:
        q[6] = q7
        d.qpos[qadr] = q
        mujoco.mj_kinematics(m, d)
        mujoco.mj_collision(m, d)
        dist = Q7_REPORT_MARGIN_M
        if d.ncon:
            geom = d.contact.geom[:d.ncon]
            pair = (tool[geom[:, 0]] & link6[geom[:, 1]]) | (link6[geom[:, 0]] & tool[geom[:, 1]])
            if pair.any():
                dist = float(np.min(d.contact.dist[:d.ncon][pair]))
        if dist > Q7_CONTACT_M:
            q7 += dist / lever_m
            continue
        # A penetration this deep cannot clear sooner either (depth changes no faster).
        step = max(Q7_BLOCK_STEP_RAD, -dist / lever_m)
        if blocked and blocked[-1][1] >= q7:
            blocked[-1][1] = q7 + step
        else:
            blocked.append([q7, q7 + step])
        q7 += step
    return np.array(blocked, dtype=float).reshape(-1, 2)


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
