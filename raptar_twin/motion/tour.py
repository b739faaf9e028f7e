"""Motion-optimal scan order (``order = "optimized"``): a shortest-time tour of each shell.

Each point gets the IK configuration the scan would select walking the grid in its base
(serpentine) order from home; the cost of moving between two points is the duration of the
time-parameterized straight joint-space motion between their configurations
(:func:`~raptar_twin.motion.trajectory.straight_duration_s`, closed form, so the full matrix is
cheap). An open tour from the previous shell's last configuration is built by nearest neighbour
and refined by 2-opt; the serpentine order refined the same way competes, so the tour never
costs more than serpentine under the model. Edges of the chosen tour whose straight line is not
collision free are planned (direct, else via home) and weighted by their planned duration, and
2-opt runs again until every edge of the tour is priced as it would be driven.

The scan selects IK by least motion from where the arm is, so a new order can meet other
configurations than the ones the tour was built on: the configurations are selected again along
the new order and the tour rebuilt on them, while that lowers the cost of the order as the scan
would drive it (``_Chain.cost_s``, which is then exactly the dry plan's motion time).

Every move the scan makes is priced: with several polarizations each point is measured in all
of them back to back, the order alternating from one point to the next
(:func:`~raptar_twin.scenario.grid.measurements`), so the chain walks those measurements, the
roll at each point and the moves from the last polarization of one point to the first of the
next included. The tour's own cost matrix averages the polarizations' configurations (a
heuristic); what decides is the chained cost, and the whole tour is kept only when it is cheaper
than the base (serpentine) order walked the same way from home; otherwise the base order is
the tour.

Shells stay in the scenario's order (one radius after the other): the probe's mount changes
little within a shell and much between shells. Unreachable points keep no configuration and go
last in their shell (the scan journals them without moving).
"""

from __future__ import annotations

import itertools
from collections.abc import Sequence
from dataclasses import dataclass, replace

import numpy as np

from raptar_twin.errors import PlanningFailure
from raptar_twin.motion.point_motion import MotionPlanner
from raptar_twin.motion.joint_planner import plan_with_fallback
from raptar_twin.motion.trajectory import straight_duration_s, time_parameterize
from raptar_twin.records import CO_POLARIZATION
from raptar_twin.scenario.grid import ScanPoint

#: Rounds of "price the tour's blocked edges, 2-opt again"; a round that finds none ends it.
MAX_PRICING_ROUNDS = 20
#: Rounds of "tour over the configurations, re-select IK along the new order"; each round
#: must lower the chained cost or the previous order stands.
REORDER_ROUNDS = 4
_IMPROVEMENT_TOL_S = 1e-9  # 2-opt gains below this are float noise, not a better tour
_UNPLANNABLE_S = 1e6  # an edge no plan exists for: finite, so 2-opt gains stay comparable


@dataclass(frozen=True)
class Tour:
    """A visiting order and what the tour model says it costs."""

    points: tuple[ScanPoint, ...]  # in visiting order
    model_motion_s: float  # sum of the priced edges of the tour (start -> first -> ... -> last)
    base_model_motion_s: float  # the same for the base order
    planned_edges: int  # edges priced by the planner (not a free straight line)


def optimized_tour(planner: MotionPlanner, points: Sequence[ScanPoint],
                   polarizations: Sequence[str] = (CO_POLARIZATION,)) -> Tour:
    """The optimized visiting order of ``points`` (given in base order), shell by shell, each
    point measured in ``polarizations`` as the scan measures it; never costlier than the base
    order under the model."""
    shells: dict[float, list[ScanPoint]] = {}
    for p in points:
        shells.setdefault(p.radius_m, []).append(p)
    pols = tuple(polarizations)
    q = q_base = planner.home_q
    ordered: list[ScanPoint] = []
    total = base_total = 0.0
    planned = 0
    for shell in shells.values():
        walk = _Walk(planner, pols, len(ordered))
        best = walk.chain(shell, q)
        for _ in range(REORDER_ROUNDS):
            order = _shell_tour(planner, q, best.configs, best.other_configs)
            # The unreachable points stay in the walk (last): a tour drops no grid point.
            again = walk.chain([best.reachable[i] for i in order] + best.unreachable, q)
            if again.cost_s >= best.cost_s - _IMPROVEMENT_TOL_S:
                break
            best = again
        base = walk.walk(shell, q_base)  # the base order as the scan walks it, from its
        # own previous shell
        ordered.extend(best.reachable + best.unreachable)
        total, base_total = total + best.cost_s, base_total + base.cost_s
        planned += best.planned_edges
        q, q_base = best.exit_q if best.reachable else q, base.exit_q if base.reachable else q_base
    if total >= base_total - _IMPROVEMENT_TOL_S:  # no gain over the whole scan: the base order
        return Tour(tuple(points), base_total, base_total, 0)
    return Tour(tuple(ordered), total, base_total, planned)


@dataclass(frozen=True)
class _Chain:
    """Points walked in one order from a start, each measured at the configurations the scan
    selects; a point's node in the tour is its first polarization's configuration and its
    last's (one and the same with a single polarization)."""

    reachable: list[ScanPoint]
    unreachable: list[ScanPoint]
    configs: np.ndarray  # (len(reachable), 7): the first polarization's configuration
    other_configs: np.ndarray  # the last polarization's (the same with one polarization)
    exit_q: np.ndarray | None  # where the arm is after the last measurement
    cost_s: float  # straight-line durations, blocked edges at their planned duration
    planned_edges: int


@dataclass(frozen=True)
class _Walk:
    """The scan's walk through one shell: ``first`` points are measured before it (they set
    which polarization each point starts with, alternating)."""

    planner: MotionPlanner
    polarizations: tuple[str, ...]
    first: int

    def chain(self, visit: list[ScanPoint], q_start: np.ndarray) -> _Chain:
        """The walk of a tour's ``visit``, its unreachable points moved last as the tour puts
        them (which shifts the polarization order of the points after them)."""
        chain = self.walk(visit, q_start)
        arranged = chain.reachable + chain.unreachable
        return chain if arranged == list(visit) else self.walk(arranged, q_start)

    def walk(self, visit: list[ScanPoint], q_start: np.ndarray) -> _Chain:
        """IK along the measurements of ``visit`` from q_start with the scan's own selection
        (least motion from the previous configuration), so the configurations (and the cost,
        each roll included) are those the run meets."""
        planner, pols = self.planner, self.polarizations
        q, cost_s, planned = q_start, 0.0, 0
        configs, reachable, unreachable = [], [], []
        for k, point in enumerate(visit):
            order = pols if (self.first + k) % 2 == 0 else pols[::-1]
            at: dict[str, np.ndarray] = {}
            for pol in order:
                target = point if len(pols) == 1 else replace(point, polarization=pol)
                best = planner.ik.solve(planner.target(target), q).best
                if best is None:
                    continue
                goal = np.array(best.q_rad)
                step_s, was_planned = _move_s(planner, q, goal)
                cost_s, planned, q = cost_s + step_s, planned + was_planned, goal
                at[pol] = goal
            if not at:
                unreachable.append(point)
                continue
            first = at.get(pols[0], next(iter(at.values())))
            configs.append((first, at.get(pols[-1], first)))
            reachable.append(point)
        both = np.array(configs).reshape(-1, 2, 7)
        return _Chain(reachable, unreachable, both[:, 0], both[:, 1],
                      q if reachable else None, cost_s, planned)


def _move_s(planner: MotionPlanner, q_a: np.ndarray, q_b: np.ndarray) -> tuple[float, int]:
    """(duration of the move as the scan drives it, 1 when it had to be planned)."""
    if planner.planner.is_edge_valid(q_a, q_b):
        return float(straight_duration_s(q_a, q_b, planner.profile,
                                         planner.scenario.robot.scaling)), 0
    return _planned_duration_s(planner, q_a, q_b), 1


def _shell_tour(planner: MotionPlanner, q_start: np.ndarray, configs: np.ndarray,
                other_configs: np.ndarray) -> list[int]:
    """Order (indices into ``configs``) of an open tour from q_start through every point;
    node 0 of the cost matrix is the start, node i + 1 is point i. With two polarizations a
    move joins either both points' first or both points' last configurations (the order
    alternates), so an edge costs the mean of the two."""
    nodes = np.vstack([q_start[None, :], configs])
    others = np.vstack([q_start[None, :], other_configs])
    scaling = planner.scenario.robot.scaling
    cost = 0.5 * (straight_duration_s(nodes[:, None, :], nodes[None, :, :], planner.profile,
                                      scaling)
                  + straight_duration_s(others[:, None, :], others[None, :, :], planner.profile,
                                        scaling))
    priced: set[tuple[int, int]] = set()
    current = list(range(len(nodes)))  # the order the configurations were chained in
    for _ in range(MAX_PRICING_ROUNDS):
        candidates = [_two_opt(_nearest_neighbour(cost), cost), _two_opt(current, cost)]
        current = min(candidates, key=lambda t: (_path_cost(t, cost), t))
        changed = False
        for a, b in itertools.pairwise(current):
            if (min(a, b), max(a, b)) in priced:
                continue
            priced.add((min(a, b), max(a, b)))
            if not planner.planner.is_edge_valid(nodes[a], nodes[b]):
                cost[a, b] = cost[b, a] = _planned_duration_s(planner, nodes[a], nodes[b])
                changed = True
        if not changed:
            break
    return [i - 1 for i in current[1:]]


def _planned_duration_s(planner: MotionPlanner, q_a: np.ndarray, q_b: np.ndarray) -> float:
    """Duration of the planned (direct, else via home) motion; prohibitive when none exists."""
    try:
        plan = plan_with_fallback(planner.planner, q_a, q_b, planner.home_q)
    except PlanningFailure:
        return _UNPLANNABLE_S
    return time_parameterize(plan.waypoints_rad, planner.profile,
                             scaling=planner.scenario.robot.scaling).duration_s


def _path_cost(tour: Sequence[int], cost: np.ndarray) -> float:
    t = np.asarray(tour)
    return float(np.sum(cost[t[:-1], t[1:]]))


def _nearest_neighbour(cost: np.ndarray) -> list[int]:
    """Open tour from node 0, always to the cheapest unvisited node (ties: lowest index)."""
    n = len(cost)
    visited = np.zeros(n, dtype=bool)
    visited[0] = True
    tour = [0]
    for _ in range(n - 1):
        row = np.where(visited, np.inf, cost[tour[-1]])
        nxt = int(np.argmin(row))
        visited[nxt] = True
        tour.append(nxt)
    return tour


def _two_opt(tour: list[int], cost: np.ndarray) -> list[int]:
    """2-opt on an open path with a fixed first node and a free last node: reverse t[i..k]
    while that shortens it (first improvement per i, best k; deterministic)."""
    t = np.array(tour)
    n = len(t)
    improved = True
    while improved:
        improved = False
        for i in range(1, n - 1):
            k = np.arange(i + 1, n)
            before = cost[t[i - 1], t[i]] + np.append(cost[t[k[:-1]], t[k[:-1] + 1]], 0.0)
            after = cost[t[i - 1], t[k]] + np.append(cost[t[i], t[k[:-1] + 1]], 0.0)
            gain = before - after
            best = int(np.argmax(gain))
            if gain[best] > _IMPROVEMENT_TOL_S:
                kk = k[best]
                t[i:kk + 1] = t[i:kk + 1][::-1].copy()
                improved = True
    return [int(x) for x in t]
