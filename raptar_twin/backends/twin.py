"""The twin backends: the as-built MuJoCo world and a robot that moves under physics.

:class:`TwinWorld` is the rig as it was *built*: the scenario's nominal rig plus a calibration
error drawn (seeded, fixed for a "day") within the declared tolerances. :class:`TwinRobot`
executes timed trajectories through the position actuators under MuJoCo physics, never by
writing qpos, waits until the arm has settled, and is the safety monitor franky-sim lacks: any
contact in the as-built world stops the motion with :class:`~raptar_twin.errors.RobotFault`
naming the geoms.

Placement errors beyond the bracket (the scenario's ``[placement]`` table, set by a fidelity
profile, all off by default): the bracket error fixed for the rig instead of redrawn daily, the horn's roll in its clamp and the DUT's re-seating on its fixture (both drawn
per day), and a manual probe station's per-point placement errors (drawn per point from the
robot's per-point generator). They act on the *true* poses only (``true_poses``); the controller
and the reference keep the nominal rig.
"""

from __future__ import annotations

import copy
import math
from collections.abc import Callable
from dataclasses import asdict, dataclass

import mujoco
import numpy as np
from mujoco import rollout

from raptar_twin.arm import get_profile
from raptar_twin.cell.scene import (
    CONTACT_SENSOR,
    Obstacle,
    Scene,
    nominal_offset,
    scene_config,
)
from raptar_twin.errors import RobotFault
from raptar_twin.geometry import (
    euler_zyx_angles,
    euler_zyx_matrix,
    make_transform,
    offset_transform,
    rot_x,
    rot_y,
    rot_z,
)
from raptar_twin.motion.trajectory import TimedTrajectory
from raptar_twin.scenario.placement_spec import PlacementSpec
from raptar_twin.scenario.spec import Scenario

SETTLE_SPEED_RAD_S = 2e-4  # every joint slower than this ...
SETTLE_HOLD_S = 0.1  # ... for this long counts as settled
MAX_SETTLE_S = 5.0
LISTENER_EVERY_S = 0.05  # state-listener cadence (sim time)
# The twin's integration step. The position servos (kp 12000 / 3000 N m/rad behind 0.1 kg m^2
# armature, implicitfast) stay stable and track within microns at 10 ms (72 Table IV points:
# worst settled flange error 1.3 um and 1.3e-4 deg, against 1.0 um at 5 ms; peak speed and
# acceleration ratios unchanged), and a probe at 5 % speed (0.13 rad/s per joint, a 0.6 m
# lever) advances under a millimetre per step, far less than any link or obstacle is thick, so
# an as-built obstacle is still caught. The scene's compiled 2 ms is left to other users.
TWIN_TIMESTEP_S = 0.01
# Panda pose repeatability is +-0.1 mm (ISO 9283, ~3 sigma); spread over the joints through a
# ~0.6 m lever arm this is a per-joint sigma of about 0.1e-3 / 3 / 0.6 rad.
_REPEATABILITY_LEVER_M = 0.6
INJECTABLE_FAULTS = ("reflex", "lost_link")
_FULL_STATE = mujoco.mjtState.mjSTATE_FULLPHYSICS
# The rig has one bracket: when its error is not redrawn daily it is drawn once, from this seed
# (the default of ``placement.bracket_seed``).
BRACKET_BUILD_SEED = 0


@dataclass(frozen=True)
class DayInstallation:
    """Per-day re-installation: horn roll in its clamp, DUT shift (m) and Z-Y-X Euler (deg)."""

    probe_roll_deg: float = 0.0
    dut_shift_m: tuple[float, float, float] = (0.0, 0.0, 0.0)
    dut_euler_deg: tuple[float, float, float] = (0.0, 0.0, 0.0)


def draw_day_installation(placement: PlacementSpec, seed: int | None) -> DayInstallation:
    if seed is None:
        return DayInstallation()
    rng = np.random.default_rng([seed, 0xDA7])
    roll, sx, sy, yaw, tilt_y, tilt_x = rng.uniform(-1.0, 1.0, 6)
    p, a = placement.dut_position_tolerance_m, placement.dut_angle_tolerance_deg
    return DayInstallation(float(roll * placement.probe_roll_tolerance_deg),
                           (float(sx * p), float(sy * p), 0.0),
                           (float(yaw * a), float(tilt_y * a), float(tilt_x * a)))


@dataclass(frozen=True)
class CalibrationError:
    """As-built minus nominal bracket: translation (m, flange frame) and Z-Y-X Euler (deg)."""

    translation_m: tuple[float, float, float]
    euler_deg: tuple[float, float, float]


class TwinWorld:
    """As-built cell for one simulated day (calibration error fixed by ``day_seed``)."""

    def __init__(self, scenario: Scenario, day_seed: int | None = 0, *,
                 calibration_error: CalibrationError | None = None,
                 obstacles: tuple[Obstacle, ...] = (),
                 placement: PlacementSpec | None = None) -> None:
        self.scenario = scenario
        rig = scenario.rig
        self.placement = placement or scenario.placement
        if calibration_error is None and self.placement.bracket_error_m is not None:
            calibration_error = CalibrationError(self.placement.bracket_error_m,
                                                 self.placement.bracket_error_deg)
        if calibration_error is None:
            seed = day_seed if self.placement.bracket_error_per_day or day_seed is None \
                else self.placement.bracket_seed
            calibration_error = draw_calibration_error(self.placement.bracket_tolerance_m,
                                                       self.placement.bracket_tolerance_deg, seed)
        self.calibration_error = calibration_error
        drawn = draw_day_installation(self.placement, day_seed)
        self.day_installation = DayInstallation(
            drawn.probe_roll_deg,
            tuple(float(a + b) for a, b in zip(drawn.dut_shift_m, self.placement.dut_offset_m)),
            drawn.dut_euler_deg)
        gamma, beta, alpha = (n + e for n, e in zip(rig.bracket_euler_deg,
                                                     calibration_error.euler_deg))
        translation = np.add(rig.bracket_translation_m, calibration_error.translation_m)
        self.T_offset_nominal = nominal_offset(rig)
        # The horn's roll in its clamp turns the aperture frame about its own boresight.
        roll = make_transform(rot_z(math.radians(self.day_installation.probe_roll_deg)))
        self.T_offset = offset_transform(gamma, beta, alpha, translation) @ roll
        self.scene = Scene(scene_config(rig, T_offset=self.T_offset, obstacles=obstacles,
                                        dut_shift_m=self.day_installation.dut_shift_m,
                                        as_built=True))
        # As-built DUT antenna frame: the (shifted) scene site, tilted as re-seated.
        R = euler_zyx_matrix(*np.radians(self.day_installation.dut_euler_deg))
        self.T_world_dut = self.scene.dut_pose() @ make_transform(R)

    def describe(self) -> dict:
        """Nominal and as-built rig, for meta.json."""
        rig = self.scenario.rig
        angles = np.degrees(euler_zyx_angles(self.T_offset[:3, :3]))
        return {
            "nominal": {"bracket_euler_deg": list(rig.bracket_euler_deg),
                        "bracket_translation_m": list(rig.bracket_translation_m),
                        "sphere_centre_m": list(rig.sphere_centre_m), "riser": rig.riser,
                        **_cell_description(rig)},
            "as_built": {"bracket_euler_deg": [float(a) for a in angles],
                         "bracket_translation_m": self.T_offset[:3, 3].tolist(),
                         "calibration_error": {
                             "translation_m": list(self.calibration_error.translation_m),
                             "euler_deg": list(self.calibration_error.euler_deg)},
                         "day_installation": {
                             "probe_roll_deg": self.day_installation.probe_roll_deg,
                             "dut_shift_m": list(self.day_installation.dut_shift_m),
                             "dut_euler_deg": list(self.day_installation.dut_euler_deg)}},
            "placement": asdict(self.placement),
        }


def _cell_description(rig) -> dict:
    """What the scenario changed of the lab's cell (nothing for the lab's own): probe, DUT body,
    objects by name (as-built-only ones marked), so meta.json says which cell was run."""
    out: dict = {}
    if rig.probe != type(rig.probe)():
        out["probe"] = {"band": rig.probe.band, "mixer_band": rig.probe.mixer_band,
                        "aperture_m": [rig.probe.aperture_e_m, rig.probe.aperture_h_m]}
    if rig.dut != type(rig.dut)():
        out["dut"] = {"shape": rig.dut.shape, "mount": rig.dut.mount,
                      **({"size_m": list(rig.dut.size_m)} if rig.dut.shape == "box"
                         else {"mesh": rig.dut.mesh.name})}
    if rig.objects:
        out["objects"] = [{"name": o.name, "shape": o.shape, "rf_role": o.rf_role,
                           "as_built_only": o.as_built_only} for o in rig.objects]
    return out


def draw_calibration_error(tolerance_m: float, tolerance_deg: float,
                           seed: int | None) -> CalibrationError:
    """Uniform within +-tolerance per axis: a bracket that passed its +-2 mm / +-1 deg check."""
    if seed is None:
        return CalibrationError((0.0, 0.0, 0.0), (0.0, 0.0, 0.0))
    rng = np.random.default_rng([seed, 0xB4AC])
    t = rng.uniform(-tolerance_m, tolerance_m, 3)
    e = rng.uniform(-tolerance_deg, tolerance_deg, 3)
    return CalibrationError(tuple(map(float, t)), tuple(map(float, e)))


@dataclass(frozen=True)
class ExecutionResult:
    duration_s: float  # simulated motion time
    steps: int
    max_speed_ratio: float  # max over steps and joints of |dq| / dq_max of the MJCF profile
    min_limit_margin_rad: float  # closest approach of any joint to its position limit
    max_accel_ratio: float = 0.0  # max over steps and joints of |ddq| / ddq_max (physics, finite
    #                               difference of the simulated joint velocities)


def _view(buffer: np.ndarray, adr: np.ndarray) -> np.ndarray:
    """The arm's entries of an MjData buffer as a live view (contiguous in the compiled cell)."""
    a = int(adr[0])
    if np.array_equal(adr, np.arange(a, a + len(adr))):
        return buffer[a:a + len(adr)]
    raise ValueError("the arm's joints must be contiguous in qpos/qvel")


class TwinRobot:
    """RobotBackend over the as-built MuJoCo world (physics, position actuators); its
    repeatability and manual-placement draws come from ``rng``
    (:class:`~raptar_twin.backends.protocols.SeededDraws`)."""

    def __init__(self, world: TwinWorld, clock, rng: np.random.Generator | None = None, *,
                 q_init_rad=None, repeatability_m: float | None = None) -> None:
        self.world = world
        self.scene: Scene = world.scene
        # Physics steps the cell without its visual-only geoms (the same dynamics to the bit);
        # observers get the full cell, whose qpos layout is the same.
        self.model = copy.copy(self.scene.collision_model)  # own copy: its own integration step
        self.display_model = self.scene.model
        self.model.opt.timestep = TWIN_TIMESTEP_S
        self.data = mujoco.MjData(self.model)
        self.clock = clock
        self.rng = rng
        self.repeatability_m = (world.scenario.robot.repeatability_m
                                if repeatability_m is None else repeatability_m)
        self.dt_s = float(self.model.opt.timestep)
        self._listener_every = max(1, int(round(LISTENER_EVERY_S / self.dt_s)))
        profile = get_profile(world.scenario.robot.profile)
        self.dq_max_rad_s = np.array(profile.dq_max_rad_s)
        self.ddq_max_rad_s2 = np.array(profile.ddq_max_rad_s2)
        q0 = np.array(world.scenario.robot.home_q_rad if q_init_rad is None else q_init_rad)
        self._qadr, self._dadr = self.scene.qpos_adr, self.scene.dof_adr
        self._dq_view = _view(self.data.qvel, self._dadr)
        # Roll-out bookkeeping: the state vector's columns of the arm's joints, the contact
        # sensor's column, and the data the state listeners are handed during a replay.
        self._state0 = np.empty(mujoco.mj_stateSize(self.model, _FULL_STATE))
        q_at = mujoco.mj_stateSize(self.model, mujoco.mjtState.mjSTATE_TIME)
        dq_at = mujoco.mj_stateSize(self.model, mujoco.mjtState.mjSTATE_TIME
                                    | mujoco.mjtState.mjSTATE_QPOS)
        self._q_cols, self._dq_cols = q_at + self._qadr, dq_at + self._dadr
        self._contact_col = int(self.model.sensor_adr[self.model.sensor(CONTACT_SENSOR).id])
        self._listener_data = mujoco.MjData(self.display_model)
        self.data.qpos[self._qadr] = q0
        self.data.ctrl[:] = q0
        mujoco.mj_forward(self.model, self.data)
        self._fault: str | None = None
        # An injected fault for the next motion (rehearsal): (kind, message, recovery_s).
        self._pending_fault: tuple[str, str, float] | None = None
        self._recovery_s = 0.0  # lab time the next recover() takes (a reflex's recovery)
        self._link_lost = False
        # Manual probe station: this point's placement error (probe frame), drawn per motion.
        self._placement = np.eye(4)
        # Observers of the physics state (the rerun recorder): (sim time s, MjData).
        self._state_listeners: list[Callable[[float, mujoco.MjData], None]] = []

    def add_state_listener(self, listener: Callable[[float, mujoco.MjData], None]) -> None:
        """Call ``listener(sim_time_s, data)`` every 50 ms of motion and at every settled pose;
        ``data`` belongs to :attr:`display_model` and holds the joint positions (``qpos``)."""
        self._state_listeners.append(listener)

    def _notify(self, t_s: float, q_rad: np.ndarray | None = None) -> None:
        """The state listeners at ``t_s``: the arm at ``q_rad`` (default: the physics state)."""
        data = self._listener_data
        data.qpos[self._qadr] = self.data.qpos[self._qadr] if q_rad is None else q_rad
        data.time = t_s
        for listener in self._state_listeners:
            listener(t_s, data)

    # --- state ---------------------------------------------------------------------------
    def joint_positions(self) -> np.ndarray:
        return self.data.qpos[self._qadr].copy()

    def joint_velocities(self) -> np.ndarray:
        return self.data.qvel[self._dadr].copy()

    def flange_pose(self) -> np.ndarray:
        return self.scene.site_pose(self.data, self.scene.flange_site)

    def true_poses(self) -> tuple[np.ndarray, np.ndarray]:
        """(T_world_probe, T_world_dut) read from the physics state (the PXA emulator's input),
        with the point's manual placement error and the as-built DUT pose."""
        T_probe = self.scene.site_pose(self.data, self.scene.probe_site) @ self._placement
        return T_probe, self.world.T_world_dut.copy()

    # --- injected faults (rehearsing a lab day) ---------------------------------------------
    def inject_fault(self, kind: str, message: str, recovery_s: float = 0.0) -> None:
        """Make the next motion fail like the real arm would: ``"reflex"`` stops it half-way
        (a recoverable fault whose ``recover()`` takes ``recovery_s`` of lab time),
        ``"lost_link"`` fails it before it moves and every later call too (the link is gone
        until a new backend connects)."""
        if kind not in INJECTABLE_FAULTS:
            raise ValueError(f"unknown robot fault {kind!r}; valid: {', '.join(INJECTABLE_FAULTS)}")
        self._pending_fault = (kind, message, float(recovery_s))

    def _check_link(self) -> None:
        if self._link_lost:
            raise RobotFault(f"robot link lost ({self._fault}); reconnect and resume the run")

    # --- motion --------------------------------------------------------------------------
    def execute(self, trajectory: TimedTrajectory) -> ExecutionResult:
        self._check_link()
        if self._fault:
            raise RobotFault(f"robot is in fault state ({self._fault}); call recover() first")
        pending, self._pending_fault = self._pending_fault, None
        if pending is not None and pending[0] == "lost_link":
            self._fault, self._link_lost = pending[1], True
            raise RobotFault(pending[1])
        q_now = self.joint_positions()
        if np.max(np.abs(trajectory.q_rad[0] - q_now)) > 1e-3:
            raise RobotFault("trajectory does not start at the current joint state "
                             f"(max deviation {np.max(np.abs(trajectory.q_rad[0] - q_now)):.4f} rad)")
        n = int(math.ceil(trajectory.duration_s / self.dt_s))
        ref = trajectory.sample(np.arange(1, n + 1) * self.dt_s)
        ref[-1] = ref[-1] + self._repeatability_offset()
        t0 = self.clock.now_s()
        if pending is not None:  # a reflex: the motion stops half-way
            self._run_until_reflex(ref[: n // 2], t0, pending)
        state, contact_step = self._roll_out(ref)
        q_log, dq_log = state[:, self._q_cols], state[:, self._dq_cols]
        if self._state_listeners:
            self._replay_to_listeners(t0, q_log, n if contact_step is None else contact_step)
        self._stop_at_contact(ref, state, contact_step)
        self.clock.sleep(n * self.dt_s)
        self._placement = self._draw_placement()
        margin = np.minimum(q_log - self.scene.q_min_rad, self.scene.q_max_rad - q_log)
        ddq = np.diff(dq_log, axis=0, prepend=dq_log[:1]) / self.dt_s if n else dq_log
        return ExecutionResult(n * self.dt_s, n,
                               float(np.max(np.abs(dq_log) / self.dq_max_rad_s)) if n else 0.0,
                               float(margin.min()) if n else math.inf,
                               float(np.max(np.abs(ddq) / self.ddq_max_rad_s2)) if n else 0.0)

    def _roll_out(self, ref: np.ndarray) -> tuple[np.ndarray, int | None]:
        """Step the commands ``ref`` (one per step) in a single call into MuJoCo, which keeps
        the per-step Python overhead out of the twin's hot path: the full physics state after
        every step, and the first step whose forward pass found a contact (None without one;
        the steps after it are not meaningful). The data is left at the last step, bit for bit
        what one ``mj_step`` per command gives."""
        m, d = self.model, self.data
        mujoco.mj_getState(m, d, self._state0, _FULL_STATE)
        state, found = rollout.rollout(m, d, self._state0, ref[None],
                                       initial_warmstart=d.qacc_warmstart[None])
        d.ctrl[:] = ref[-1]
        hit = np.flatnonzero(found[0, :, self._contact_col])
        return state[0], (int(hit[0]) if hit.size else None)

    def _stop_at_contact(self, ref: np.ndarray, state: np.ndarray, k: int | None) -> None:
        """With a contact at step ``k`` of a roll-out: back to the state before that step, step
        it again so the data holds the contacts it found (the rolled-out data has gone on past
        them), and fault naming them."""
        if k is None:
            return
        m, d = self.model, self.data
        mujoco.mj_setState(m, d, self._state0 if k == 0 else state[k - 1], _FULL_STATE)
        d.ctrl[:] = ref[k]
        mujoco.mj_step(m, d)
        self._on_contact(k * self.dt_s)

    def _replay_to_listeners(self, t0: float, q_log: np.ndarray, n_steps: int) -> None:
        """The state listeners' cadence (every ``LISTENER_EVERY_S`` and the last step) over the
        first ``n_steps`` rolled-out steps; they read ``qpos`` (and mocap) of the data given."""
        every = self._listener_every
        last = n_steps - 1
        for k in range(n_steps):
            if k % every == 0 or k == last:
                self._notify(t0 + (k + 1) * self.dt_s, q_log[k])

    def _run_until_reflex(self, ref: np.ndarray, t0: float, fault: tuple[str, str, float]) -> None:
        if len(ref):
            self._stop_at_contact(ref, *self._roll_out(ref))
        self.clock.sleep(len(ref) * self.dt_s)
        self._hold_here()
        self._notify(t0 + len(ref) * self.dt_s)
        _, message, self._recovery_s = fault
        self._fault = message
        raise RobotFault(f"{message} at t = {len(ref) * self.dt_s:.3f} s into the motion",
                         recoverable=True)

    def _draw_placement(self) -> np.ndarray:
        """Manual probe station: where the operator actually put the probe, relative to the
        intended pose (probe frame); identity for a robot-held probe."""
        imp = self.world.placement
        if self.rng is None or not imp.manual:
            return np.eye(4)
        t = self.rng.normal(0.0, imp.manual_position_sigma_m, 3)
        tilt_x, tilt_y = np.radians(self.rng.normal(0.0, imp.manual_pointing_sigma_deg, 2))
        roll = math.radians(float(self.rng.normal(0.0, imp.manual_roll_sigma_deg)))
        return make_transform(rot_z(roll) @ rot_y(tilt_y) @ rot_x(tilt_x), t)

    def _repeatability_offset(self) -> np.ndarray:
        if self.rng is None or self.repeatability_m <= 0:
            return np.zeros(len(self._qadr))
        sigma = self.repeatability_m / 3.0 / _REPEATABILITY_LEVER_M
        return self.rng.normal(0.0, sigma, len(self._qadr))

    def _on_contact(self, t_s: float) -> None:
        d, names = self.data, self.scene.collision_geom_names
        worst = min(range(d.ncon), key=lambda i: d.contact[i].dist)
        c = d.contact[worst]
        a, b = names[c.geom1], names[c.geom2]
        self._fault = f"contact {a} <-> {b}"
        self._hold_here()
        raise RobotFault(f"contact in the as-built world: {a} <-> {b} "
                         f"(depth {-c.dist * 1000:.2f} mm) at t = {t_s:.3f} s into the motion")

    def _hold_here(self) -> None:
        self.data.ctrl[:] = self.joint_positions()

    def wait_settled(self, speed_rad_s: float = SETTLE_SPEED_RAD_S, hold_s: float = SETTLE_HOLD_S,
                     timeout_s: float = MAX_SETTLE_S) -> float:
        """Step with the final command held until every joint is slower than ``speed_rad_s`` for
        ``hold_s``; returns the settling time (s, simulated) and advances the clock by it."""
        m, d, dq_view = self.model, self.data, self._dq_view
        hold_steps = max(1, int(round(hold_s / self.dt_s)))
        quiet, steps = 0, 0
        max_steps = int(timeout_s / self.dt_s)
        while quiet < hold_steps:
            if steps >= max_steps:
                raise RobotFault(f"arm did not settle within {timeout_s} s (max joint speed "
                                 f"{np.max(np.abs(self.joint_velocities())):.2e} rad/s)")
            mujoco.mj_step(m, d)
            steps += 1
            if d.ncon:
                self._on_contact(steps * self.dt_s)
            quiet = quiet + 1 if np.abs(dq_view).max() < speed_rad_s else 0
        settle_s = steps * self.dt_s
        self.clock.sleep(settle_s)
        self._notify(self.clock.now_s())  # the settled pose the measurement is taken at
        return settle_s

    def stop(self) -> None:
        self._hold_here()

    def recover(self) -> None:
        """Clear a fault (the twin's analogue of franky's automatic error recovery); a reflex's
        recovery takes its lab time, a lost link cannot be recovered."""
        self._check_link()
        self.clock.sleep(self._recovery_s)
        self._fault, self._recovery_s = None, 0.0
        self._hold_here()

    def close(self) -> None:
        pass
