"""Joint-space motion planning with OMPL (paper Algorithm 1, planning half).

This module does not know the scene: validity is a callable ``is_valid(q) -> bool`` (the MuJoCo
collision checker in the real pipeline) and probe travel comes from an optional
``probe_position(q) -> xyz_m`` callable. It is the only module that imports ``ompl``.

Motion validation (used for the straight-line edge, inside OMPL, during simplification and for
the final re-validation) checks the states of a straight joint-space edge such that consecutive
checked states differ by at most ``max_joint_step_rad`` in every joint AND, when
``probe_position`` is given, their probe positions are at most ``max_probe_step_m`` apart
(chord distance; each sub-interval already spans at most 1 deg per joint, where chord and arc
agree to well under a percent). Whichever criterion is finer wins; the joint grid is refined
adaptively only where the probe moves too far.

The check is discrete: a state between two checked ones lies within half a step of one of them
(0.5 deg per joint, 1 mm of probe travel), so continuous safety comes from the validity
checker's clearance margin (the collision checker's ``min_clearance_m``, 2 mm by default), which
must cover that half step.

With ``edge_certifier`` (the collision checker's conservative advancement in the real pipeline)
an edge is first given to it: True accepts the edge (every state of it certified, not only
sampled ones), False rejects it (a visited state is invalid or touching), None (undecided:
grazing pairs make its steps too short) falls back to the discrete check above. Such an edge
needs a handful of checks instead of one per degree and per 2 mm of probe travel.

``JointSpacePlanner.plan``: straight-line edge first (no planner call when it is free), else the
chosen OMPL planner, then simplification (OMPL vertex reduction, then seeded full and partial
shortcuts and greedy vertex pruning done here, every new edge through the same edge check) and
a final re-validation of every edge. OMPL 2.0.1's ``partialShortcutPath`` and
``ropeShortcutPath`` were not used: they returned edges that cut obstacle corners.

Determinism: with ``seed`` set, every ``plan`` call reseeds OMPL's global seed generator
(``ompl.util.RNG.setSeed``) before any OMPL object of that call exists, so a call's result depends
only on (seed, q_start, q_goal, settings), not on earlier calls. OMPL prints an error when the seed
changes after the first RNG was created but still reseeds the generator (verified on 2.0.1);
the message is silenced. Exceptions: PRM / PRMstar grow the roadmap while a second thread checks
for a solution, so how far the roadmap grows before the stop is timing-dependent; and with
``optimize=True`` anytime planners run until the timeout, which is also timing-dependent. Every
other planner in :data:`PLANNERS` stops at its first exact solution (the objective's cost
threshold is infinity, plus an exact-solution termination condition because AORRTC ignores the
threshold) and is reproducible.

OMPL 2.0.1 binding notes: states come from ``space.allocState()`` and index like lists; a plain
Python callable is accepted as validity checker; a Python subclass of ``ob.MotionValidator`` may
override only ``checkMotion(s1, s2)`` (the ``lastValid`` overload forwards to it without filling
``lastValid``, so KPIECE-family planners just lose partial extensions). nanobind reports "leaked"
instances at interpreter exit for OMPL objects still alive then; no OMPL object outlives a
``plan`` call here, so nothing is reported (nanobind's ``set_leak_warnings`` is not exposed).
That includes exceptions: one raised inside a callback would, through its frames' ``f_back``,
keep the frame that called ``solve`` (and all its OMPL objects) alive, so callback errors are
stored without frames (traceback kept as a note) and re-raised after OMPL is torn down.
"""

from __future__ import annotations

import math
import time
import traceback
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
from ompl import base as ob
from ompl import geometric as og
from ompl import util as ou

from raptar_twin.errors import InvalidSetting, PlanningFailure, unknown_choice
from raptar_twin.scenario.motion_spec import PLANNER_NAMES
from raptar_twin.scenario.motion_spec import resolve_planner_name as scenario_planner_name

if TYPE_CHECKING:
    from raptar_twin.arm import RobotProfile

N_JOINTS = 7
DEFAULT_PLANNER = "RRTConnect"

PLANNERS: dict[str, Callable[[ob.SpaceInformation], ob.Planner]] = {
    name: getattr(og, name) for name in PLANNER_NAMES if hasattr(og, name)
}

# Consecutive waypoints closer than this (max-norm) are one waypoint.
_DUPLICATE_TOL_RAD = 1e-12
# Adaptive probe refinement stops below this joint-space interval (guards a discontinuous
# probe_position callable against endless subdivision).
_MIN_REFINE_STEP_RAD = 1e-9
# Shortcutting budget (attempt counts, not time, so results do not depend on machine speed).
_SHORTCUT_MAX_STEPS = 200
_SHORTCUT_MAX_EMPTY_STEPS = 40
_SHORTCUT_MIN_SPAN_FRACTION = 0.02
_SHORTCUT_MIN_GAIN_RAD = 1e-6
_FULL_SHORTCUT_PROBABILITY = 0.3


def resolve_planner_name(name: str) -> str:
    """The canonical planner name (case-insensitive match) of a planner this OMPL wheel binds,
    or InvalidSetting (a ValueError) listing the choices."""
    canonical = scenario_planner_name(name)
    if canonical not in PLANNERS:
        raise InvalidSetting(unknown_choice("planner", name, PLANNERS))
    return canonical


@dataclass(frozen=True, eq=False)
class PlanResult:
    """A collision-free joint path (rad), every edge re-validated by the planner's edge check.

    ``path_length_rad`` is the sum over consecutive waypoints of sum_j |dq_j| (L1 joint travel,
    the paper's joint path length). ``planner`` is the configured planner name, also when
    ``straight_line`` is True (the free straight edge made a planner call unnecessary).
    ``planning_time_s`` is wall time of the whole call, including failed attempts before a home
    fallback succeeded.
    """

    waypoints_rad: np.ndarray
    planner: str
    planning_time_s: float
    path_length_rad: float
    straight_line: bool
    home_fallback: bool

    def __post_init__(self) -> None:
        arr = np.array(self.waypoints_rad, dtype=float)  # own copy, so freezing cannot leak
        if arr.ndim != 2 or arr.shape[1] != N_JOINTS or arr.shape[0] < 2:
            raise ValueError(f"waypoints_rad must have shape (N>=2, {N_JOINTS}), got {arr.shape}")
        arr.setflags(write=False)
        object.__setattr__(self, "waypoints_rad", arr)


def path_length_rad(waypoints_rad: np.ndarray) -> float:
    """Sum over consecutive waypoints of sum_j |dq_j| (rad)."""
    w = np.asarray(waypoints_rad, dtype=float)
    return float(np.abs(np.diff(w, axis=0)).sum())


def _dedupe(waypoints: np.ndarray) -> np.ndarray:
    keep = [0]
    for i in range(1, len(waypoints)):
        if np.max(np.abs(waypoints[i] - waypoints[keep[-1]])) > _DUPLICATE_TOL_RAD:
            keep.append(i)
    if keep[-1] != len(waypoints) - 1:  # keep the exact goal, drop its near-duplicate
        keep[-1] = len(waypoints) - 1
    out = waypoints[keep]
    return out if len(out) >= 2 else np.vstack([waypoints[0], waypoints[-1]])


def _bisection_order(n: int) -> list[int]:
    """Indices 1..n in coarse-to-fine order (midpoints first) so collisions are found early."""
    order: list[int] = [n]
    queue = [(0, n)]
    while queue:
        nxt = []
        for lo, hi in queue:
            if hi - lo < 2:
                continue
            mid = (lo + hi) // 2
            order.append(mid)
            nxt += [(lo, mid), (mid, hi)]
        queue = nxt
    return order


@contextmanager
def _ompl_quiet() -> Iterator[None]:
    """Silence OMPL's console output (its info/debug chatter would pollute CLI stdout/stderr)."""
    previous = ou.getLogLevel()
    ou.setLogLevel(ou.LOG_NONE)
    try:
        yield
    finally:
        ou.setLogLevel(previous)


def _ompl_seed(seed: int) -> int:
    # OMPL rejects seed 0 and takes a 32-bit unsigned value.
    return 1 + int(seed) % 2_147_483_646


@dataclass(frozen=True)
class PlannerSettings:
    """How a :class:`JointSpacePlanner` plans: the planner, its time budget and seed, and the
    resolution of the discrete edge check (see the module doc).

    ``timeout_s`` bounds the OMPL solve (0 is allowed: the planner then gets no time).
    ``optimize=False`` stops anytime planners at their first exact solution."""

    planner: str = DEFAULT_PLANNER
    timeout_s: float = 2.0
    seed: int | None = None
    optimize: bool = False
    max_joint_step_rad: float = math.radians(1.0)
    max_probe_step_m: float = 0.002


class JointSpacePlanner:
    """Plans collision-free joint paths for one robot profile and one validity callable."""

    def __init__(
        self,
        profile: RobotProfile,
        is_valid: Callable[[np.ndarray], bool],
        settings: PlannerSettings = PlannerSettings(),
        *,
        probe_position: Callable[[np.ndarray], np.ndarray] | None = None,
        edge_certifier: Callable[[np.ndarray, np.ndarray], bool | None] | None = None,
    ) -> None:
        """``edge_certifier(q_a, q_b)``: see the module doc."""
        max_joint_step_rad = settings.max_joint_step_rad
        max_probe_step_m, timeout_s = settings.max_probe_step_m, settings.timeout_s
        self.profile = profile
        self.q_min_rad = np.asarray(profile.q_min_rad, dtype=float)
        self.q_max_rad = np.asarray(profile.q_max_rad, dtype=float)
        if self.q_min_rad.shape != (N_JOINTS,) or self.q_max_rad.shape != (N_JOINTS,):
            raise ValueError(f"profile joint limits must have {N_JOINTS} entries")
        if not np.all(self.q_min_rad < self.q_max_rad):
            raise ValueError("profile joint limits must satisfy q_min_rad < q_max_rad")
        if max_joint_step_rad <= 0 or max_probe_step_m <= 0:
            raise InvalidSetting("max_joint_step_rad and max_probe_step_m must be positive")
        if timeout_s < 0 or not math.isfinite(timeout_s):
            raise InvalidSetting(f"timeout_s must be finite and >= 0, got {timeout_s}")
        self.is_valid = is_valid
        self.probe_position = probe_position
        self.max_joint_step_rad = float(max_joint_step_rad)
        self.max_probe_step_m = float(max_probe_step_m)
        self.planner_name = resolve_planner_name(settings.planner)
        self.timeout_s = float(timeout_s)
        self.seed = settings.seed
        self.optimize = settings.optimize
        self.edge_certifier = edge_certifier
        # Within one plan call an edge is often asked about twice (pruning, then the final
        # re-validation): the check is deterministic, so the answer is kept for the call.
        self._edge_memo: dict[bytes, bool] | None = None

    # ---- configuration and edge checks -------------------------------------------------

    def _as_q(self, q: np.ndarray, which: str) -> np.ndarray:
        arr = np.asarray(q, dtype=float).reshape(-1)
        if arr.shape != (N_JOINTS,) or not np.all(np.isfinite(arr)):
            raise PlanningFailure(f"{which} configuration must be {N_JOINTS} finite joint angles")
        return arr

    def check_configuration(self, q: np.ndarray, which: str) -> np.ndarray:
        """Return ``q`` as an array, or raise PlanningFailure naming ``which`` (start/goal/home)."""
        arr = self._as_q(q, which)
        outside = np.flatnonzero((arr < self.q_min_rad) | (arr > self.q_max_rad))
        if outside.size:
            j = int(outside[0])
            raise PlanningFailure(
                f"{which} configuration outside joint limits: joint {j + 1} = {arr[j]:.6f} rad "
                f"not in [{self.q_min_rad[j]:.6f}, {self.q_max_rad[j]:.6f}]"
            )
        if not self.is_valid(arr):
            raise PlanningFailure(f"{which} configuration invalid (rejected by the validity checker)")
        return arr

    def edge_states(self, q_a: np.ndarray, q_b: np.ndarray) -> np.ndarray:
        """All states the edge check visits, in path order, including both ends: (K, 7)."""
        t = self._edge_params(np.asarray(q_a, float), np.asarray(q_b, float), lambda q: True)
        assert t is not None
        dq = np.asarray(q_b, float) - np.asarray(q_a, float)
        return np.asarray(q_a, float) + t[:, None] * dq

    def is_edge_valid(self, q_a: np.ndarray, q_b: np.ndarray) -> bool:
        """Straight joint-space edge check; ``q_a`` is assumed valid (OMPL's convention)."""
        q_a, q_b = np.asarray(q_a, float), np.asarray(q_b, float)
        memo = self._edge_memo
        if memo is not None:
            key = q_a.tobytes() + q_b.tobytes()
            if key in memo:
                return memo[key]
        valid = None
        if self.edge_certifier is not None:
            valid = self.edge_certifier(q_a, q_b)
        if valid is None:
            valid = self._edge_params(q_a, q_b, self.is_valid) is not None
        if memo is not None:
            memo[key] = valid
        return valid

    def is_path_valid(self, waypoints_rad: np.ndarray) -> bool:
        """Every waypoint and every edge of a polyline path valid and inside the joint limits."""
        w = np.asarray(waypoints_rad, dtype=float)
        if np.any(w < self.q_min_rad) or np.any(w > self.q_max_rad):
            return False
        if not self.is_valid(w[0]):
            return False
        return all(self.is_edge_valid(w[i], w[i + 1]) for i in range(len(w) - 1))

    def _edge_params(self, q_a, q_b, valid) -> np.ndarray | None:
        """Edge parameters t in [0, 1] meeting both step criteria; None at the first invalid one.

        The joint grid is checked first (coarse-to-fine), so an edge through an obstacle is
        usually rejected before any probe position is computed; only then is the grid refined
        where the probe would move more than ``max_probe_step_m`` between checked states.
        """
        dq = q_b - q_a
        span = float(np.max(np.abs(dq)))
        n = max(1, math.ceil(span / self.max_joint_step_rad - 1e-12))
        t = np.linspace(0.0, 1.0, n + 1)
        for i in _bisection_order(n):
            if not valid(q_a + t[i] * dq):
                return None
        if self.probe_position is None or span == 0.0:
            return t
        probe = self.probe_position
        p = [np.asarray(probe(q_a + ti * dq), float) for ti in t]
        min_dt = _MIN_REFINE_STEP_RAD / span
        out = [0.0]
        for i in range(n):
            # Depth-first refinement of interval (t[i], t[i+1]); stack holds (t0, p0, t1, p1).
            stack = [(t[i], p[i], t[i + 1], p[i + 1])]
            while stack:
                t0, p0, t1, p1 = stack.pop()
                d = float(np.linalg.norm(p1 - p0))
                if d <= self.max_probe_step_m or (t1 - t0) <= min_dt:
                    out.append(t1)
                    continue
                m = math.ceil(d / self.max_probe_step_m)
                ts = np.linspace(t0, t1, m + 1)
                ps = [p0] + [np.asarray(probe(q_a + tk * dq), float) for tk in ts[1:-1]] + [p1]
                for tk in ts[1:-1]:
                    if not valid(q_a + tk * dq):
                        return None
                # Push in reverse so intervals pop (and append) in increasing t.
                for k in range(m - 1, -1, -1):
                    stack.append((ts[k], ps[k], ts[k + 1], ps[k + 1]))
        return np.asarray(out)

    # ---- planning ----------------------------------------------------------------------

    def plan(self, q_start: np.ndarray, q_goal: np.ndarray, *,
             straight_line_first: bool = True) -> PlanResult:
        """Collision-free path from q_start to q_goal, or PlanningFailure with the reason.

        ``straight_line_first=False`` always calls the planner (planner benchmarks)."""
        self._edge_memo = {}
        try:
            return self._plan(q_start, q_goal, straight_line_first)
        finally:
            self._edge_memo = None

    def _plan(self, q_start, q_goal, straight_line_first: bool) -> PlanResult:
        t0 = time.perf_counter()
        qs = self.check_configuration(q_start, "start")
        qg = self.check_configuration(q_goal, "goal")
        if straight_line_first and self.is_edge_valid(qs, qg):
            w = np.vstack([qs, qg])
            return PlanResult(w, self.planner_name, time.perf_counter() - t0,
                              path_length_rad(w), straight_line=True, home_fallback=False)
        raw = self._solve(qs, qg)
        w = self._shortcut(raw)
        if not self.is_path_valid(w):
            # The simplified path failed re-validation: fall back to the raw planner path.
            w = _dedupe(raw)
            if not self.is_path_valid(w):
                raise PlanningFailure(
                    f"{self.planner_name} returned a path that fails re-validation")
        return PlanResult(w, self.planner_name, time.perf_counter() - t0,
                          path_length_rad(w), straight_line=False, home_fallback=False)

    def _solve(self, qs: np.ndarray, qg: np.ndarray) -> np.ndarray:
        """OMPL planner + vertex reduction; the waypoints (N, 7) or PlanningFailure.

        Errors are raised here, outside :meth:`_run_ompl`, so no exception traceback holds a
        frame that still references OMPL objects (such a frame, kept alive by a caller, would
        survive to interpreter exit and trigger nanobind's leak report).
        """
        errors: list[BaseException] = []
        w, status = self._run_ompl(qs, qg, errors)
        if errors:
            raise errors[0]
        if w is None:
            raise PlanningFailure(
                f"{self.planner_name} found no path within {self.timeout_s:g} s ({status})")
        # OMPL ends exactly at the given states, but pin them against float round-trips.
        w[0], w[-1] = qs, qg
        return w

    def _run_ompl(self, qs: np.ndarray, qg: np.ndarray,
                  errors: list[BaseException]) -> tuple[np.ndarray | None, str]:
        # holder: the termination condition, so a failing callback can stop the solve. It is
        # emptied in ``finally``: holder -> ptc -> pdef -> si -> callbacks -> holder would be a
        # reference cycle through C++ that Python's GC cannot see.
        holder: list = []
        try:
            return self._run_ompl_inner(qs, qg, errors, holder)
        finally:
            holder.clear()

    def _run_ompl_inner(self, qs, qg, errors, holder) -> tuple[np.ndarray | None, str]:
        is_valid = _guarded(lambda st: self.is_valid(_to_q(st)), errors, holder)
        edge_ok = _guarded(lambda s1, s2: self.is_edge_valid(_to_q(s1), _to_q(s2)), errors, holder)
        with _ompl_quiet():
            if self.seed is not None:
                ou.RNG.setSeed(_ompl_seed(self.seed))
            space = ob.RealVectorStateSpace(N_JOINTS)
            bounds = ob.RealVectorBounds(N_JOINTS)
            for j in range(N_JOINTS):
                bounds.setLow(j, float(self.q_min_rad[j]))
                bounds.setHigh(j, float(self.q_max_rad[j]))
            space.setBounds(bounds)
            si = ob.SpaceInformation(space)
            si.setStateValidityChecker(is_valid)
            si.setMotionValidator(_CallbackMotionValidator(si, edge_ok))
            si.setup()
            setup = og.SimpleSetup(si)
            start, goal = space.allocState(), space.allocState()
            for j in range(N_JOINTS):
                start[j] = float(qs[j])
                goal[j] = float(qg[j])
            setup.setStartAndGoalStates(start, goal)
            objective = ob.PathLengthOptimizationObjective(si)
            if not self.optimize:
                objective.setCostThreshold(ob.Cost(math.inf))  # any solution satisfies: stop
            setup.setOptimizationObjective(objective)
            setup.setPlanner(PLANNERS[self.planner_name](si))
            ptc = ob.timedPlannerTerminationCondition(self.timeout_s)
            if not self.optimize:
                # AORRTC ignores the satisfied cost threshold; stop it at the first exact solution.
                ptc = ob.plannerOrTerminationCondition(
                    ptc, ob.exactSolnPlannerTerminationCondition(setup.getProblemDefinition()))
            holder.append(ptc)
            status = setup.solve(ptc).asString()
            if errors or not setup.haveExactSolutionPath():
                return None, status
            path = setup.getSolutionPath()
            # Only vertex reduction: it validates through our motion validator. OMPL 2.0.1's
            # partialShortcutPath / ropeShortcutPath returned edges that cut obstacle corners
            # (not validated by the motion validator), so shortcutting is done in _shortcut.
            og.PathSimplifier(si).reduceVertices(path)
            w = np.array([_to_q(path.getState(i)) for i in range(path.getStateCount())])
        return w, status

    def _shortcut(self, waypoints: np.ndarray) -> np.ndarray:
        """Shorten a valid path: greedy vertex pruning, then seeded random full and partial
        (single-joint, Geraerts & Overmars) shortcuts, then pruning again. Every new edge goes
        through :meth:`is_edge_valid`. A partial shortcut on joint j straightens joint j between
        two path points, which directly lowers the L1 length (sum of each joint's travel)."""
        rng = np.random.default_rng(self.seed)
        w = self._prune(_dedupe(waypoints))
        empty = 0
        for _ in range(_SHORTCUT_MAX_STEPS):
            if empty >= _SHORTCUT_MAX_EMPTY_STEPS or len(w) < 3:
                break
            candidate = self._try_shortcut(w, rng)
            if candidate is None:
                empty += 1
            else:
                w, empty = candidate, 0
        return self._prune(_dedupe(w))

    def _prune(self, w: np.ndarray) -> np.ndarray:
        """Greedy: from each kept waypoint jump to the farthest one reachable by a valid edge
        (few corners = few rest-to-rest stops)."""
        kept = [0]
        i = 0
        while i < len(w) - 1:
            for j in range(len(w) - 1, i, -1):
                if j == i + 1 or self.is_edge_valid(w[i], w[j]):
                    kept.append(j)
                    i = j
                    break
        return w[kept]

    def _try_shortcut(self, w: np.ndarray, rng: np.random.Generator) -> np.ndarray | None:
        """One random shortcut attempt; the shorter valid path, or None."""
        seg = np.abs(np.diff(w, axis=0)).sum(axis=1)
        cum = np.concatenate([[0.0], np.cumsum(seg)])
        total = cum[-1]
        s_a, s_b = np.sort(rng.uniform(0.0, total, 2))
        if s_b - s_a < _SHORTCUT_MIN_SPAN_FRACTION * total:
            return None
        w, i_a = _insert_at(w, cum, s_a)
        cum = np.concatenate([[0.0], np.cumsum(np.abs(np.diff(w, axis=0)).sum(axis=1))])
        w, i_b = _insert_at(w, cum, s_b)
        if i_b - i_a < 2:
            return None  # a and b on one segment: nothing to shorten
        old_length = path_length_rad(w[i_a:i_b + 1])
        if rng.uniform() < _FULL_SHORTCUT_PROBABILITY:
            middle = w[[i_a, i_b]]
        else:
            middle = w[i_a:i_b + 1].copy()
            j = int(rng.integers(N_JOINTS))
            steps = np.abs(np.diff(middle, axis=0)).sum(axis=1)
            u = np.concatenate([[0.0], np.cumsum(steps)]) / max(steps.sum(), 1e-300)
            middle[:, j] = middle[0, j] + u * (middle[-1, j] - middle[0, j])
            if not all(self.is_valid(q) for q in middle[1:-1]):
                return None
        if path_length_rad(middle) >= old_length - _SHORTCUT_MIN_GAIN_RAD:
            return None
        if not all(self.is_edge_valid(middle[k], middle[k + 1]) for k in range(len(middle) - 1)):
            return None
        return np.vstack([w[:i_a], middle, w[i_b + 1:]])


def _insert_at(w: np.ndarray, cum: np.ndarray, s: float) -> tuple[np.ndarray, int]:
    """Insert the path point at L1 arc parameter ``s`` (snap to a vertex when within 1e-9)."""
    i = int(np.clip(np.searchsorted(cum, s, side="right") - 1, 0, len(w) - 2))
    if abs(s - cum[i]) <= 1e-9:
        return w, i
    if abs(cum[i + 1] - s) <= 1e-9:
        return w, i + 1
    frac = (s - cum[i]) / (cum[i + 1] - cum[i])
    q = w[i] + frac * (w[i + 1] - w[i])
    return np.vstack([w[:i + 1], q, w[i + 1:]]), i + 1


def _to_q(state) -> np.ndarray:
    return np.array([state[i] for i in range(N_JOINTS)])


def _guarded(fn: Callable[..., bool], errors: list[BaseException],
             holder: list) -> Callable[..., bool]:
    """Wrap a callback so a Python exception cannot unwind through OMPL's C++ (or its threads):
    the first one is recorded in ``errors`` (re-raised after solve), the state is rejected and
    the termination condition in ``holder`` (if any) is triggered."""

    def wrapped(*args) -> bool:
        if errors:
            return False
        try:
            return bool(fn(*args))
        except BaseException as exc:
            # Keep the traceback as text only: its frames' f_back chain leads to the frame
            # that called solve and would keep every OMPL object of this plan alive.
            tb = exc.__traceback__.tb_next if exc.__traceback__ is not None else None
            exc.add_note("raised inside an OMPL callback:\n" + "".join(traceback.format_tb(tb)))
            errors.append(exc.with_traceback(None))
            del exc, tb
            if holder:
                holder[0].terminate()  # stop the planner now instead of at its timeout
            return False

    return wrapped


class _CallbackMotionValidator(ob.MotionValidator):
    """OMPL motion validator delegating to a Python edge check (holds no OMPL object, so no
    reference cycle through C++ keeps the SpaceInformation alive after a plan)."""

    def __init__(self, si: ob.SpaceInformation, edge_ok: Callable[[object, object], bool]) -> None:
        super().__init__(si)
        self._edge_ok = edge_ok

    def checkMotion(self, s1, s2) -> bool:  # noqa: N802 (OMPL's name)
        return self._edge_ok(s1, s2)


def plan_with_fallback(
    planner: JointSpacePlanner,
    q_start: np.ndarray,
    q_goal: np.ndarray,
    q_home: np.ndarray,
) -> PlanResult:
    """Algorithm 1: plan directly; on failure plan start->home and home->goal; else unreachable.

    Invalid goal (or start) configurations fail at once: no route via home can fix them.
    """
    t0 = time.perf_counter()
    qs = planner.check_configuration(q_start, "start")
    try:
        qg = planner.check_configuration(q_goal, "goal")
    except PlanningFailure as exc:
        raise PlanningFailure(f"unreachable: {exc}") from exc
    try:
        return planner.plan(qs, qg)
    except PlanningFailure as direct:
        direct_error = direct
    try:
        qh = planner.check_configuration(q_home, "home")
        if np.max(np.abs(qs - qh)) <= _DUPLICATE_TOL_RAD or np.max(np.abs(qg - qh)) <= _DUPLICATE_TOL_RAD:
            raise PlanningFailure("home coincides with start or goal")
        to_home = planner.plan(qs, qh)
        from_home = planner.plan(qh, qg)
    except PlanningFailure as via:
        raise PlanningFailure(f"unreachable: direct: {direct_error}; via home: {via}") from via
    w = np.vstack([to_home.waypoints_rad, from_home.waypoints_rad[1:]])
    return PlanResult(w, planner.planner_name, time.perf_counter() - t0, path_length_rad(w),
                      straight_line=False, home_fallback=True)
