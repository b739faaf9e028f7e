"""Probe pose -> admissible joint configurations (Algorithm 1, first half).

Candidates: the probe target is turned into a flange target (``T_probe @ inv(T_offset)``), for
both tool-roll variants (0 and 180 deg about the boresight: a linearly polarized horn sees the
same field), and frankik enumerates every analytic branch over a sweep of q7 (plus q_start's own
q7, so the least-motion branch is never missed between samples). frankik's ``ik_full`` takes the
*flange* pose; its ``fk`` returns the Franka Hand TCP (flange @ ``FrankaHandTCPOffset``): the
Hand TCP never enters here. When no analytic candidate is admissible, mink's differential IK
continues from q_start (and from home) as a last resort; mink also polishes any analytic solution
whose pose error exceeds :data:`POSE_TOLERANCE_M`.

Filters, in cost order: joint limits of the scenario's robot profile, singularity
(sigma_min of the flange Jacobian > eps), collision with minimum clearance. Selection: least
joint motion from q_start, or largest clearance. Every evaluated-and-rejected candidate carries
its reason.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import frankik
import mujoco
import numpy as np

from raptar_twin.arm import RobotProfile
from raptar_twin.cell.collision import CollisionChecker
from raptar_twin.geometry import pose_error, roll_about_z
from raptar_twin.scenario.motion_spec import IKSpec

POSE_TOLERANCE_M = 1e-9  # analytic solutions are exact to ~1e-12; polish anything worse
POSE_TOLERANCE_RAD = 1e-9
ROLL_VARIANTS_RAD = (0.0, math.pi)
MAX_CLEARANCE_CANDIDATES = 24  # clearance costs ~1 ms each: rank only the nearest ones


@dataclass(frozen=True)
class Admissible:
    q_rad: tuple[float, ...]
    motion_rad: float  # ||q - q_start||_2
    sigma_min: float
    clearance_m: float | None  # computed in max_clearance mode only
    roll_rad: float
    source: str  # "frankik" or "mink"


@dataclass(frozen=True)
class Rejection:
    q_rad: tuple[float, ...]
    reason: str


@dataclass(frozen=True)
class IKResult:
    admissible: tuple[Admissible, ...]  # best first
    rejections: tuple[Rejection, ...]
    n_candidates: int
    solve_time_s: float
    reason: str | None = None  # why nothing is admissible
    not_evaluated: int = field(default=0)  # candidates after the selection was already settled

    @property
    def best(self) -> Admissible | None:
        return self.admissible[0] if self.admissible else None


class IKSolver:
    def __init__(self, checker: CollisionChecker, profile: RobotProfile, spec: IKSpec,
                 home_q_rad=None, max_admissible: int = 4) -> None:
        self.checker = checker
        self.scene = checker.scene
        self.profile = profile
        self.spec = spec
        self.q_min = np.array(profile.q_min_rad)
        self.q_max = np.array(profile.q_max_rad)
        self.home_q = None if home_q_rad is None else np.array(home_q_rad, dtype=float)
        self.max_admissible = max_admissible
        self.q7_sweep = np.linspace(self.q_min[6], self.q_max[6], spec.q7_samples)
        self._jac = np.zeros((6, self.scene.model.nv))
        self._jac_cols = self.scene.dof_adr
        self._mink = None

    # --- candidate generation ---------------------------------------------------------------
    def flange_targets(self, T_world_probe: np.ndarray) -> dict[float, np.ndarray]:
        """Flange target per tool-roll variant; the roll is about the probe boresight (the probe
        sits off the flange axis, so rolling the flange itself would move the aperture)."""
        return {roll: self.scene.flange_from_probe(roll_about_z(T_world_probe, roll))
                for roll in ROLL_VARIANTS_RAD}

    def analytic_candidates(self, targets: dict[float, np.ndarray], q_start: np.ndarray):
        """All frankik branches over the q7 sweep, for both roll variants: (q (N,7), roll (N,))."""
        qs, rolls, counts = [], [], []
        q7_values = np.append(self.q7_sweep, np.clip(q_start[6], self.q_min[6], self.q_max[6]))
        for roll, T in targets.items():
            for q7 in q7_values.tolist():
                sols = frankik.ik_full(T, q_start, q7, False)
                qs.append(sols)
                rolls.append(roll)
                counts.append(len(sols))
        q = np.concatenate(qs)
        roll = np.repeat(rolls, counts).astype(float)
        ok = ~np.isnan(q).any(axis=1)
        return q[ok], roll[ok]

    def sigma_min(self, q_rad) -> float:
        """Smallest singular value of the 6x7 flange Jacobian (m/rad and rad/rad rows)."""
        m, d = self.checker.model, self.checker.data
        d.qpos[self.scene.qpos_adr] = q_rad
        mujoco.mj_kinematics(m, d)
        mujoco.mj_comPos(m, d)
        mujoco.mj_jacSite(m, d, self._jac[:3], self._jac[3:], self.scene.flange_site)
        return float(np.linalg.svd(self._jac[:, self._jac_cols], compute_uv=False)[-1])

    def _limit_violation(self, q: np.ndarray) -> str | None:
        low = np.nonzero(q < self.q_min)[0]
        high = np.nonzero(q > self.q_max)[0]
        if low.size:
            j = low[0]
            return f"joint limits: joint{j + 1} {q[j]:.4f} < {self.q_min[j]:.4f} rad"
        if high.size:
            j = high[0]
            return f"joint limits: joint{j + 1} {q[j]:.4f} > {self.q_max[j]:.4f} rad"
        return None

    def _admissibility(self, q: np.ndarray) -> tuple[str | None, float]:
        """(rejection reason or None, sigma_min) for one in-limit candidate."""
        sigma = self.sigma_min(q)
        if sigma <= self.spec.sigma_min:
            return f"near singular: sigma_min(J) {sigma:.4f} <= {self.spec.sigma_min}", sigma
        # is_free is check().free at a fraction of the cost; check() only to name the contact.
        if not self.checker.is_free(q):
            return f"collision/clearance: {self.checker.check(q).describe()}", sigma
        return None, sigma

    # --- solve --------------------------------------------------------------------------------
    def solve(self, T_world_probe: np.ndarray, q_start) -> IKResult:
        t0 = time.perf_counter()
        q_start = np.asarray(q_start, dtype=float)
        targets = self.flange_targets(T_world_probe)
        q_all, roll_all = self.analytic_candidates(targets, q_start)
        outside = ((q_all < self.q_min) | (q_all > self.q_max)).any(axis=1)
        rejections = [Rejection(tuple(q), self._limit_violation(q)) for q in q_all[outside]]
        in_q, in_roll = q_all[~outside], roll_all[~outside]
        motion = np.linalg.norm(in_q - q_start, axis=1)
        order = np.argsort(motion, kind="stable")
        admissible: list[Admissible] = []
        evaluated = 0
        clearance_mode = self.spec.selection == "max_clearance"
        budget = MAX_CLEARANCE_CANDIDATES if clearance_mode else self.max_admissible
        for i in order:
            if len(admissible) >= budget:
                break
            q, roll = in_q[i], in_roll[i]
            evaluated += 1
            q = self._polish(q, targets[float(roll)])
            reason, sigma = self._admissibility(q)
            if reason:
                rejections.append(Rejection(tuple(q), reason))
                continue
            clearance = self.checker.clearance_m(q) if clearance_mode else None
            admissible.append(Admissible(tuple(q), float(motion[i]), sigma, clearance,
                                         float(roll), "frankik"))
        if not admissible and len(q_all):
            # Reachable but every analytic branch blocked: a continuation may find a
            # configuration between the q7 samples. With no analytic solution at all the pose is
            # outside the workspace and mink cannot do better.
            admissible.extend(self._mink_fallback(targets, q_start, rejections))
        if clearance_mode:
            admissible.sort(key=lambda a: -(a.clearance_m or 0.0))
        admissible = admissible[: self.max_admissible]
        reason = None
        if not admissible:
            reason = _summarize(rejections, len(q_all))
        return IKResult(tuple(admissible), tuple(rejections), len(q_all),
                        time.perf_counter() - t0, reason, len(in_q) - evaluated)

    def _polish(self, q: np.ndarray, T_target: np.ndarray) -> np.ndarray:
        T_reached, _ = self.scene.fk(q)
        dp, dr = pose_error(T_reached, T_target)
        if dp <= POSE_TOLERANCE_M and dr <= POSE_TOLERANCE_RAD:
            return q
        return self._mink_solver().solve(T_target, q)[0]

    def _mink_fallback(self, targets, q_start, rejections) -> list[Admissible]:
        seeds = [q_start] + ([self.home_q] if self.home_q is not None else [])
        found = []
        for seed in seeds:
            for roll, T_target in targets.items():
                q, converged = self._mink_solver().solve(T_target, seed)
                if not converged:
                    rejections.append(Rejection(tuple(q), "mink continuation did not converge"))
                    continue
                reason = self._limit_violation(q)
                sigma = 0.0
                if reason is None:
                    reason, sigma = self._admissibility(q)
                if reason:
                    rejections.append(Rejection(tuple(q), f"mink: {reason}"))
                    continue
                found.append(Admissible(tuple(q), float(np.linalg.norm(q - q_start)), sigma,
                                        None, roll, "mink"))
        found.sort(key=lambda a: a.motion_rad)
        return found

    def _mink_solver(self) -> MinkContinuation:
        if self._mink is None:
            self._mink = MinkContinuation(self.scene, self.q_min, self.q_max)
        return self._mink


class MinkContinuation:
    """Differential IK (mink, QP per step) on the scene's model toward a flange target."""

    def __init__(self, scene, q_min, q_max, max_iters: int = 300, dt_s: float = 0.05) -> None:
        import mink

        self.mink = mink
        self.scene = scene
        self.model = scene.model
        self.configuration = mink.Configuration(self.model)
        self.task = mink.FrameTask("panda/flange", "site", position_cost=1.0,
                                   orientation_cost=1.0, lm_damping=1e-6)
        self.limits = [mink.ConfigurationLimit(self.model)]
        self.q_min, self.q_max = q_min, q_max
        self.max_iters, self.dt_s = max_iters, dt_s

    def solve(self, T_flange_target: np.ndarray, q_init) -> tuple[np.ndarray, bool]:
        mink = self.mink
        q_full = np.zeros(self.model.nq)
        q_full[self.scene.qpos_adr] = np.clip(q_init, self.q_min, self.q_max)
        self.configuration.update(q_full)
        self.task.set_target(mink.SE3.from_matrix(T_flange_target))
        for _ in range(self.max_iters):
            err = self.task.compute_error(self.configuration)
            if np.linalg.norm(err[:3]) < POSE_TOLERANCE_M and np.linalg.norm(err[3:]) < POSE_TOLERANCE_RAD:
                return self.configuration.q[self.scene.qpos_adr].copy(), True
            vel = mink.solve_ik(self.configuration, [self.task], self.dt_s, "daqp", damping=1e-9,
                                limits=self.limits)
            self.configuration.integrate_inplace(vel, self.dt_s)
        q = self.configuration.q[self.scene.qpos_adr].copy()
        T_reached, _ = self.scene.fk(q)
        dp, dr = pose_error(T_reached, T_flange_target)
        return q, bool(dp < 1e-6 and dr < 1e-5)


def _summarize(rejections: list[Rejection], n_candidates: int) -> str:
    if n_candidates == 0 and not rejections:
        return "unreachable: no analytic IK solution (target outside the workspace)"
    if not rejections:
        return f"unreachable: no IK solution ({n_candidates} candidates)"
    kinds: dict[str, int] = {}
    for r in rejections:
        kinds[r.reason.split(":")[0]] = kinds.get(r.reason.split(":")[0], 0) + 1
    parts = ", ".join(f"{k} x{v}" for k, v in sorted(kinds.items(), key=lambda kv: -kv[1]))
    example = next(r.reason for r in rejections if not r.reason.startswith("mink"))\
        if any(not r.reason.startswith("mink") for r in rejections) else rejections[0].reason
    return f"no admissible configuration of {n_candidates} candidates ({parts}); e.g. {example}"
