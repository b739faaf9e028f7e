"""Corner-reflector self-test: is the measured peak where the known beam points?

The self-test scenario (``scenarios/selftest_corner_reflector.toml``) puts a target with a known
beam direction at the sphere centre: the corner reflector re-radiating a ~10 deg beam toward
``(dut_beam_tilt_phi_deg, dut_beam_tilt_deg)`` of its ``[rf]`` table. A scan of it checks the
whole pose chain at once: if the lab's nominal rig is wrong (a bracket mounted 10 deg off its
declared yaw, a wrong sphere centre, a swapped offset), the probe is not where the controller
believes and the measured peak moves off the expected grid node.

Pass criterion: the measured peak (maximum valid power) lies within one grid step of the
expected direction, in both phi (wrapped) and theta.

Calibration: beyond pass/fail, the scan estimates the bracket's mounting error, a rigid turn
of the L part about the flange centre: yaw about the flange axis, pitch about the flange y axis.
Such a turn swings the aperture sideways by the lever of its offset (about 50 mm) and turns the
horn's polarization and pointing with it, so the scan reads the beam displaced. Two fits:

* the sub-grid peak: a paraboloid in dB (the Gaussian beam's exact form, and the first terms of
  any smooth peak) over the readings within ``FIT_WINDOW_DB`` of the maximum, in azimuthal
  equidistant coordinates around the maximum node, by generalized least squares under the
  cell's noise model (independent reading noise plus the DUT's drift, correlated in lab time:
  the rings are scanned one after another, so drift alone would tilt the pattern along theta);
  its vertex and, by the delta method, the vertex's covariance;
* the bracket: the cell's RF model (noise-free) evaluated at the *executed* probe poses --
  forward kinematics of the journaled joints, turned by a candidate bracket -- plus a common
  level and a MAX-HOLD term (a tone in noise reads high by about b * sqrt(N / S)), fitted to the
  same readings by Gauss-Newton under the same noise covariance. The executed poses matter: the
  planner may reach a point with the probe rolled 180 deg about its boresight (the same
  polarization), and there the same bracket error moves the aperture the other way. The
  parameter covariance gives the yaw and pitch uncertainty; whatever the model does not
  describe widens it (a white model-error term raises chi^2 / dof to 1).

One scan observes the aperture's sideways displacement (and the horn's roll): a translation
error of the bracket reads as the yaw and pitch that would cause it (the estimate assumes the
declared translation).
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from pathlib import Path

from raptar_twin.errors import ScenarioError
from raptar_twin.run_layout import RunLayout
from raptar_twin.scenario.spec import Scenario

# Two directions closer than this (deg) count as the same grid node.
ANGLE_EPS_DEG = 1e-6
# The peak fit uses the beam's core: measurements within this of the maximum (the self-test
# beam's -12 dB contour is one beamwidth across, where a Gaussian beam is still exactly a
# paraboloid in dB and the floor and sidelobes are not reached) ...
FIT_WINDOW_DB = 12.0
# ... and within this arc of the maximum node (a stray reflection elsewhere never enters).
FIT_RADIUS_DEG = 20.0
PARABOLOID_TERMS = 6  # 1, u, v, u^2, v^2, u v
# Step (deg) of the numerical derivatives of the geometry.
GEOMETRY_STEP_DEG = 1e-3
NEWTON_ITERATIONS = 20


@dataclass(frozen=True)
class PeakFit:
    """The paraboloid's vertex: the sub-grid peak direction and its 1-sigma uncertainty."""

    phi_deg: float
    theta_deg: float
    phi_arc_sigma_deg: float  # along e_phi, as arc (phi * sin theta)
    theta_sigma_deg: float
    correlation: float
    points: int
    residual_rms_db: float
    covariance_deg2: tuple[tuple[float, float], tuple[float, float]]  # (theta, phi arc)
    window: tuple[tuple[float, float, float], ...] = ()  # (phi, theta, radius) of the points fitted


@dataclass(frozen=True)
class BracketEstimate:
    """The bracket's mounting error (rigid turn about the flange) that explains the peak."""

    yaw_deg: float  # about the flange axis
    pitch_deg: float  # about the flange y axis
    yaw_sigma_deg: float
    pitch_sigma_deg: float
    correlation: float
    aperture_shift_mm: tuple[float, float]  # the implied sideways shift (probe x = e_theta, y)
    peak: PeakFit | None  # None: the readings around the maximum are no single peak
    points: int = 0  # readings in the fit


@dataclass(frozen=True)
class SelfTestResult:
    ok: bool
    expected_phi_deg: float
    expected_theta_deg: float
    measured_phi_deg: float | None
    measured_theta_deg: float | None
    dphi_deg: float
    dtheta_deg: float
    phi_steps: float | None  # |offset| in grid steps
    theta_steps: float | None
    message: str
    bracket: BracketEstimate | None = None
    bracket_message: str = ""


def expected_direction(scenario: Scenario) -> tuple[float, float]:
    """(phi_deg, theta_deg) of the self-test target's beam, from the scenario's [rf] table."""

    rf = scenario.rf
    if not scenario.rig.corner_reflector:
        raise ScenarioError(scenario.source, "rig.corner_reflector",
                            "must be true for the corner-reflector self-test")
    return rf.dut_beam_tilt_phi_deg % 360.0, rf.dut_beam_tilt_deg


def grid_steps(scenario: Scenario) -> tuple[float, float]:
    """(dphi, dtheta) of the scan: the coarsest over the shells (one step = the pass band)."""
    dphi = max(s.dphi_deg for s in scenario.grid.shells)
    dthetas = [b - a for s in scenario.grid.shells for a, b in zip(s.theta_deg, s.theta_deg[1:])]
    if not dthetas:
        raise ScenarioError(scenario.source, "grid.shells", "the self-test needs >= 2 theta rings")
    return dphi, max(dthetas)


def _wrap_deg(d: float) -> float:
    return (d + 180.0) % 360.0 - 180.0


def check_peak(scenario: Scenario, peak_phi_deg: float | None,
               peak_theta_deg: float | None) -> SelfTestResult:
    phi0, theta0 = expected_direction(scenario)
    dphi, dtheta = grid_steps(scenario)
    if peak_phi_deg is None or peak_theta_deg is None:
        return SelfTestResult(False, phi0, theta0, None, None, dphi, dtheta, None, None,
                              "no valid measurement: no peak to check")
    # At the pole every phi is the same direction.
    near_pole = min(theta0, peak_theta_deg) < ANGLE_EPS_DEG
    dp = 0.0 if near_pole else abs(_wrap_deg(peak_phi_deg - phi0))
    dt = abs(peak_theta_deg - theta0)
    ok = dp <= dphi + ANGLE_EPS_DEG and dt <= dtheta + ANGLE_EPS_DEG
    verdict = "ok" if ok else "FAILED"
    message = (f"{verdict}: peak at (phi {peak_phi_deg:g}, theta {peak_theta_deg:g}) deg, expected "
               f"({phi0:g}, {theta0:g}) within one step ({dphi:g}, {dtheta:g}) deg; off by "
               f"{dp / dphi:.1f} phi steps, {dt / dtheta:.1f} theta steps")
    if not ok:
        message += ("; the probe is not where the nominal rig says: check the bracket offset "
                    "(T_offset), the sphere centre and the scenario's rig")
    return SelfTestResult(ok, phi0, theta0, peak_phi_deg, peak_theta_deg, dphi, dtheta,
                          dp / dphi, dt / dtheta, message)


def check_run(run_dir: str | Path) -> SelfTestResult:
    """Check a finished self-test run directory (its scenario.toml, metrics.json and journal):
    the peak criterion and the bracket estimate."""
    from raptar_twin.campaign.journal import read_journal
    from raptar_twin.campaign.rundir import load_metrics
    from raptar_twin.records import latest_by_index
    from raptar_twin.scenario.loader import load_scenario

    run_dir = Path(run_dir)
    layout = RunLayout(run_dir)
    scenario = load_scenario(layout.scenario)
    metrics = load_metrics(run_dir)
    result = check_peak(scenario, metrics.get("peak_phi_deg"), metrics.get("peak_theta_deg"))
    records = [r for r in latest_by_index(read_journal(layout.journal).records).values()
               if r.valid and r.power_dbm is not None]
    samples = [(r.phi_deg, r.theta_deg, float(r.power_dbm), r.lab_time_s, r.radius_m,
                r.noise_floor_dbm) for r in records]
    estimate, why = estimate_bracket(scenario, samples, executed_probe_poses(scenario, records))
    if estimate is None:
        return replace(result, bracket_message=f"no bracket estimate: {why}")
    return replace(result, bracket=estimate, bracket_message=bracket_message(estimate))


def bracket_message(e: BracketEstimate) -> str:
    p = e.peak
    peak = ("no single peak around the maximum" if p is None else
            f"fitted peak (phi {p.phi_deg:.2f}, theta {p.theta_deg:.2f}) deg +- "
            f"({p.phi_arc_sigma_deg:.2f} arc, {p.theta_sigma_deg:.2f}) "
            f"(residual {p.residual_rms_db:.2f} dB RMS)")
    return (f"{peak}; from {e.points} readings: bracket yaw {e.yaw_deg:+.2f} +- "
            f"{e.yaw_sigma_deg:.2f} deg, pitch {e.pitch_deg:+.2f} +- {e.pitch_sigma_deg:.2f} deg "
            f"(1 sigma, correlation {e.correlation:+.2f}): the aperture "
            f"{e.aperture_shift_mm[0]:+.2f} mm along e_theta, {e.aperture_shift_mm[1]:+.2f} mm "
            f"along the probe's y, if the bracket's translation is as declared")


# --- the peak fit ---------------------------------------------------------------------------------

def _design(u, v):
    import numpy as np

    return np.column_stack([np.ones_like(u), u, v, u * u, v * v, u * v])


def _vertex(params):
    """(u, v) of the paraboloid's stationary point, or None unless it is a maximum."""
    import numpy as np

    _, b, c, d, e, f = params
    H = np.array([[2 * d, f], [f, 2 * e]])
    if not (H[0, 0] < 0 and np.linalg.det(H) > 0):
        return None
    return np.linalg.solve(H, -np.array([b, c]))


def _tangent_frame(phi_deg: float, theta_deg: float):
    """(e_r, e_theta, e_phi) at a direction: the axes of the local coordinates below."""
    import numpy as np

    from raptar_twin.geometry import sphere_direction

    p, t = np.radians(phi_deg), np.radians(theta_deg)
    return (sphere_direction(phi_deg, theta_deg),
            np.array([np.cos(t) * np.cos(p), np.cos(t) * np.sin(p), -np.sin(t)]),
            np.array([-np.sin(p), np.cos(p), 0.0]))


def _to_tangent(frame, phi_deg, theta_deg):
    """Azimuthal equidistant coordinates (deg) around the frame's direction: (u, v) along
    (e_theta, e_phi), |(u, v)| the exact angle to it, so a beam whose level falls with the square
    of the angle from its axis is a paraboloid in them (phi * sin theta is not, 15 deg apart)."""
    import numpy as np

    t, p = np.radians(np.asarray(theta_deg, float)), np.radians(np.asarray(phi_deg, float))
    d = np.stack([np.sin(t) * np.cos(p), np.sin(t) * np.sin(p), np.cos(t)], axis=-1)
    r0, et, ep = frame
    rho = np.degrees(np.arccos(np.clip(d @ r0, -1.0, 1.0)))
    psi = np.arctan2(d @ ep, d @ et)
    return rho * np.cos(psi), rho * np.sin(psi)


def _from_tangent(frame, u: float, v: float) -> tuple[float, float]:
    """(theta, phi) deg of the tangent coordinates (u, v)."""
    import numpy as np

    r0, et, ep = frame
    rho, psi = np.radians(np.hypot(u, v)), np.arctan2(v, u)
    d = np.cos(rho) * r0 + np.sin(rho) * (np.cos(psi) * et + np.sin(psi) * ep)
    return (float(np.degrees(np.arccos(np.clip(d[2], -1.0, 1.0)))),
            float(np.degrees(np.arctan2(d[1], d[0])) % 360.0))


@dataclass(frozen=True)
class NoiseModel:
    """The reading noise of the cell (dB): independent per reading, plus the DUT's output drift,
    an Ornstein-Uhlenbeck process in lab time (so readings taken close together share it)."""

    reading_sigma_db: float = 0.0
    drift_sigma_db: float = 0.0
    drift_tau_s: float = 1.0

    @classmethod
    def of(cls, scenario: Scenario) -> NoiseModel:
        rf = scenario.rf
        return cls(rf.analyzer_jitter_sigma_db, rf.dut_drift_sigma_db, rf.dut_drift_tau_s)

    def covariance(self, times_s, extra_sigma_db: float = 0.0):
        import numpy as np

        t = np.asarray(times_s, float)
        C = self.drift_sigma_db**2 * np.exp(-np.abs(t[:, None] - t[None, :]) / self.drift_tau_s)
        return C + np.eye(t.size) * (self.reading_sigma_db**2 + extra_sigma_db**2)


def _gls(A, y, C):
    """Generalized least squares: (params, their covariance, chi^2)."""
    import numpy as np

    W = np.linalg.inv(C)
    cov = np.linalg.inv(A.T @ W @ A)
    params = cov @ A.T @ W @ y
    r = y - A @ params
    return params, cov, float(r @ W @ r)


def _gls_with_model_error(A, y, noise: NoiseModel, times_s):
    """GLS under the noise model, with a white model-error term added until chi^2 / dof = 1:
    whatever the paraboloid does not describe (receiver statistics at lower SNR, reflections)
    widens the uncertainty instead of being ignored."""
    import numpy as np

    dof = len(y) - A.shape[1]
    extra = 0.0
    params, cov, chi2 = _gls(A, y, noise.covariance(times_s, 0.0)) \
        if noise.reading_sigma_db > 0 or noise.drift_sigma_db > 0 else (None, None, np.inf)
    if chi2 > dof:
        lo, hi = 0.0, 10.0
        for _ in range(60):  # bisection: chi^2 falls monotonically as the model error grows
            mid = 0.5 * (lo + hi)
            if _gls(A, y, noise.covariance(times_s, mid))[2] > dof:
                lo = mid
            else:
                hi = mid
        extra = hi
        params, cov, chi2 = _gls(A, y, noise.covariance(times_s, extra))
    return params, cov, extra


def _core(a, window_db: float | None = FIT_WINDOW_DB):
    """Mask of the beam's core: within ``window_db`` of the maximum and ``FIT_RADIUS_DEG`` of it."""
    import numpy as np

    if window_db is None:
        return np.ones(len(a), bool)
    phi0, theta0, top = a[int(np.argmax(a[:, 2])), :3]
    u, v = _to_tangent(_tangent_frame(phi0, theta0), a[:, 0], a[:, 1])
    return (a[:, 2] >= top - window_db) & (np.hypot(u, v) <= FIT_RADIUS_DEG)


def fit_peak(samples, noise: NoiseModel | None = None,
             window_db: float | None = FIT_WINDOW_DB) -> tuple[PeakFit | None, str]:
    """Paraboloid fit (dB) to ``(phi_deg, theta_deg, power_dbm[, lab_time_s])`` samples around
    their maximum, weighted by the noise model; (None, why) when the data do not define a peak.
    ``window_db`` None: every sample enters (a window chosen already)."""
    import numpy as np

    rows = [tuple(x)[:5] + (0.0, 0.0)[:max(0, 5 - len(x))] for x in samples]
    a = np.asarray(rows, float).reshape(-1, 5)
    if len(a) == 0:
        return None, "no valid measurement"
    phi0, theta0, _ = a[int(np.argmax(a[:, 2])), :3]
    frame = _tangent_frame(phi0, theta0)
    u, v = _to_tangent(frame, a[:, 0], a[:, 1])
    keep = _core(a, window_db)
    u, v, y, times = u[keep], v[keep], a[keep, 2], a[keep, 3]
    n = int(keep.sum())
    if n <= PARABOLOID_TERMS + 1 or len(np.unique(np.round(u, 6))) < 3 \
            or len(np.unique(np.round(v, 6))) < 3:
        return None, (f"{n} measurements within {FIT_WINDOW_DB:g} dB of the maximum, not three "
                      "distinct theta and phi values each around it: the grid does not resolve "
                      "the beam")
    A = _design(u, v)
    params, cov_params, _ = _gls_with_model_error(A, y, noise or NoiseModel(), times)
    resid = y - A @ params
    vertex = _vertex(params)
    if vertex is None:
        return None, "the measured pattern around the maximum is not peaked (no maximum fits)"
    if abs(vertex[0]) > np.abs(u).max() or abs(vertex[1]) > np.abs(v).max():
        return None, "the fitted peak lies outside the measured beam: extend the grid around it"
    J = np.zeros((2, PARABOLOID_TERMS))
    for k in range(PARABOLOID_TERMS):
        h = 1e-6 * max(1.0, abs(params[k]))
        up, dn = params.copy(), params.copy()
        up[k] += h
        dn[k] -= h
        J[:, k] = (_vertex(up) - _vertex(dn)) / (2 * h)
    cov = J @ cov_params @ J.T
    theta, phi = _from_tangent(frame, *vertex)
    st, sp = float(np.sqrt(cov[0, 0])), float(np.sqrt(cov[1, 1]))
    window = tuple((float(p), float(t), float(r)) for (p, t), r in
                   zip(a[keep, :2], a[keep, 4]))
    return PeakFit(phi, theta, sp, st, float(cov[0, 1] / (st * sp)), n,
                   float(np.sqrt(np.mean(resid**2))),
                   ((float(cov[0, 0]), float(cov[0, 1])), (float(cov[1, 0]), float(cov[1, 1]))),
                   window), ""


# --- the bracket: the cell's model at the executed poses -----------------------------------------

def _mounting_rotation(yaw_deg: float, pitch_deg: float):
    import numpy as np

    from raptar_twin.geometry import rot_y, rot_z

    return rot_z(np.radians(yaw_deg)) @ rot_y(np.radians(pitch_deg))


def bracket_mounting_error(scenario: Scenario, yaw_deg: float, pitch_deg: float = 0.0):
    """The as-built error (``CalibrationError``) of a bracket mounted ``yaw_deg`` about the flange
    axis and ``pitch_deg`` about the flange y axis off its declared orientation: the whole L part
    turns about the flange centre, so the horn's offset turns with it (not only its angles)."""
    import numpy as np

    from raptar_twin.backends.twin import CalibrationError
    from raptar_twin.geometry import euler_zyx_angles, offset_transform

    rig = scenario.rig
    T = offset_transform(*rig.bracket_euler_deg, rig.bracket_translation_m)
    R_e = _mounting_rotation(yaw_deg, pitch_deg)
    moved = R_e @ T[:3, 3]
    angles = np.degrees(euler_zyx_angles(R_e @ T[:3, :3]))
    euler = [_wrap_deg(a - n) for a, n in zip(angles, rig.bracket_euler_deg)]
    return CalibrationError(tuple(float(x) for x in moved - T[:3, 3]),
                            tuple(float(x) for x in euler))


def bracket_yaw_mounting_error(scenario: Scenario, yaw_deg: float):
    """:func:`bracket_mounting_error` with no pitch."""
    return bracket_mounting_error(scenario, yaw_deg, 0.0)


class ScanModel:
    """The cell's RF model (patterns, polarization, reflections; noise-free) read at the true
    aperture poses of a scan's points when the bracket is turned by (yaw, pitch): the tone the
    scan would measure."""

    def __init__(self, scenario: Scenario, points, executed_probe_poses=None) -> None:
        """``executed_probe_poses``: {(phi, theta, radius): T_world_probe} of the nominal rig at
        the journaled joints (forward kinematics), where the arm really went; a point without
        one is taken at its commanded pose."""
        from raptar_twin.geometry import offset_transform, probe_pose
        from raptar_twin.records import point_key
        from raptar_twin.rf import build_rf_model
        from raptar_twin.scenario.grid import sphere_centre_transform
        from raptar_twin.scenario.objects import rf_plates

        rig = scenario.rig
        self.model = build_rf_model(scenario.rf, base_dir=scenario.base_dir,
                                    plates=rf_plates(rig, scenario.rf))
        self.T_offset = offset_transform(*rig.bracket_euler_deg, rig.bracket_translation_m)
        self.T_dut = sphere_centre_transform(scenario)
        self.points = list(points)  # (phi_deg, theta_deg, radius_m)
        executed = executed_probe_poses or {}
        self.T_flange = [executed.get(point_key(p, t, r), probe_pose(self.T_dut, p, t, r))
                         @ _invert(self.T_offset) for p, t, r in self.points]

    def pattern_dbm(self, yaw_deg: float, pitch_deg: float):
        import numpy as np

        from raptar_twin.geometry import make_transform

        T_true = make_transform(_mounting_rotation(yaw_deg, pitch_deg)) @ self.T_offset
        return np.array([self.model.link_budget(F @ T_true, self.T_dut).total_power_dbm
                         for F in self.T_flange])


def executed_probe_poses(scenario: Scenario, records) -> dict:
    """{point_key(phi, theta, radius): nominal-rig probe pose at the record's journaled
    joints}."""
    from raptar_twin.cell import joint_poses
    from raptar_twin.cell.scene import nominal_scene

    return joint_poses.executed_probe_poses(nominal_scene(scenario.rig), records)


def _invert(T):
    from raptar_twin.geometry import invert

    return invert(T)


class _BracketFit:
    """The readings against the cell's model: yaw and pitch of the bracket, a common level and
    the MAX-HOLD bias coefficient (``x`` = yaw, pitch, level, bias)."""

    def __init__(self, model: ScanModel, y, hold) -> None:
        self.model, self.y, self.hold = model, y, hold

    def jacobian(self, x):
        import numpy as np

        J = np.ones((self.y.size, 4))  # then the level and the hold bias
        J[:, 3] = self.hold
        for k in range(2):
            up, dn = x.copy(), x.copy()
            up[k] += GEOMETRY_STEP_DEG
            dn[k] -= GEOMETRY_STEP_DEG
            J[:, k] = (self.model.pattern_dbm(up[0], up[1])
                       - self.model.pattern_dbm(dn[0], dn[1])) / (2 * GEOMETRY_STEP_DEG)
        return J

    def residual(self, x):
        return self.y - self.model.pattern_dbm(x[0], x[1]) - x[2] - x[3] * self.hold

    def solve(self, x, W):
        """Gauss-Newton under weights ``W`` (the pattern is smooth in yaw and pitch): (x, cov),
        or (None, None) when the scan does not determine them."""
        import numpy as np

        for _ in range(NEWTON_ITERATIONS):
            J = self.jacobian(x)
            normal = J.T @ W @ J
            if np.linalg.cond(normal) > 1e12:
                return None, None
            dx = np.linalg.solve(normal, J.T @ W @ self.residual(x))
            x = x + dx
            if np.max(np.abs(dx[:2])) < 1e-6:
                return x, np.linalg.inv(J.T @ W @ self.jacobian(x))
        return None, None

    def fit(self, x0, noise: NoiseModel, times):
        """The fit under the readings' noise model; what the model does not describe widens
        the uncertainty (an extra variance raised until chi^2 / dof is 1)."""
        import numpy as np

        extra = 0.0
        for _ in range(2):
            W = np.linalg.inv(noise.covariance(times, extra))
            x, cov = self.solve(x0, W)
            if x is None:
                return None, None
            r = self.residual(x)
            dof = self.y.size - 4
            if float(r @ W @ r) <= dof:
                break
            lo, hi = extra, 10.0
            for _ in range(60):
                mid = 0.5 * (lo + hi)
                Wm = np.linalg.inv(noise.covariance(times, mid))
                lo, hi = (mid, hi) if float(r @ Wm @ r) > dof else (lo, mid)
            extra, x0 = hi, x
        return x, cov


def estimate_bracket(scenario: Scenario, samples,
                     executed_probe_poses=None) -> tuple[BracketEstimate | None, str]:
    """Fit the peak of a self-test scan (``(phi, theta, power_dbm, lab_time_s, radius_m)``
    samples) and invert the cell's model to the bracket's yaw and pitch (see
    :class:`ScanModel` for ``executed_probe_poses``)."""
    import numpy as np

    from raptar_twin.geometry import offset_transform

    peak, _ = fit_peak(samples, NoiseModel.of(scenario))
    # A bracket far off gives no single peak (points the planner reached with the probe rolled
    # 180 deg see the displacement mirrored); the model fit does not need one.
    a = np.asarray([tuple(x)[:3] for x in samples], float).reshape(-1, 3)
    rows = [x for x, k in zip(samples, _core(a)) if k] if len(a) else []
    if len(rows) < PARABOLOID_TERMS + 2:
        return None, (f"{len(rows)} readings within {FIT_WINDOW_DB:g} dB of the maximum: the "
                      "scan does not resolve the beam")
    y = np.array([x[2] for x in rows], float)
    times = np.array([x[3] for x in rows], float)
    # MAX HOLD of a tone in noise reads high by about b * sqrt(N / S) (dB, the largest in-phase
    # noise excursion over the hold): a regressor from each reading's own SNR, b fitted.
    hold = np.array([10.0 ** (-(x[2] - x[5]) / 20.0) if len(x) > 5 and x[5] is not None else 0.0
                     for x in rows])
    model = ScanModel(scenario, [(x[0], x[1], x[4]) for x in rows], executed_probe_poses)
    # The cell's model (at the executed poses) with a common level, fitted to the readings.
    x0 = np.array([0.0, 0.0, float(np.mean(y - model.pattern_dbm(0.0, 0.0))), 0.0])
    x, cov = _BracketFit(model, y, hold).fit(x0, NoiseModel.of(scenario), times)
    if x is None:
        return None, "the scan does not determine the bracket's yaw and pitch"
    yaw, pitch = float(x[0]), float(x[1])
    sy, sp = float(np.sqrt(cov[0, 0])), float(np.sqrt(cov[1, 1]))
    rig = scenario.rig
    T = offset_transform(*rig.bracket_euler_deg, rig.bracket_translation_m)
    shift = T[:3, :3].T @ ((_mounting_rotation(yaw, pitch) - np.eye(3)) @ T[:3, 3])
    return BracketEstimate(yaw, pitch, sy, sp, float(cov[0, 1] / (sy * sp)),
                           (float(1e3 * shift[0]), float(1e3 * shift[1])), peak, len(rows)), ""


def run_selftest(scenario: Scenario, *, out: str | Path | None = None, seed: int = 0,
                 day: int = 0) -> tuple[SelfTestResult, Path]:
    """Run the self-test scenario on the twin and check its peak; returns (result, run dir)."""
    from raptar_twin.campaign.run import run_campaign

    expected_direction(scenario)  # fail fast on a scenario that is no self-test
    run = run_campaign(scenario, out=out, seed=seed, day=day, rrd=False, progress=False)
    return check_run(run.run_dir), run.run_dir
