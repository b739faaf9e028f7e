"""Corner-reflector self-test: is the measured peak where the known beam points?

The self-test scenario (``scenarios/selftest_corner_reflector.toml``) puts a target with a known
beam direction at the sphere centre: the corner reflector re-radiating a ~10 deg beam toward
``(dut_beam_tilt_phi_deg, dut_beam_tilt_deg)`` of its ``[rf]`` table. A scan of it checks the
whole pose chain at once: if the lab's nominal rig is wrong (a bracket mounted 10 deg off its
declared yaw, a wrong sphere centre, a swapped offset), the probe is not where the controller
believes and the measured peak moves off the expected grid node.

Pass criterion: the measured peak (maximum valid power) lies within one grid step of the
expected direction, in both phi (wrapped) and theta.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from raptar_twin.errors import ScenarioError
from raptar_twin.scenario.spec import Scenario

# Two directions closer than this (deg) count as the same grid node.
ANGLE_EPS_DEG = 1e-6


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
    """Check a finished self-test run directory (its scenario.toml and metrics.json)."""
    from raptar_twin.campaign.journal import SCENARIO_NAME
    from raptar_twin.campaign.rundir import load_metrics
    from raptar_twin.scenario.spec import load_scenario

    run_dir = Path(run_dir)
    scenario = load_scenario(run_dir / SCENARIO_NAME)
    metrics = load_metrics(run_dir)
    return check_peak(scenario, metrics.get("peak_phi_deg"), metrics.get("peak_theta_deg"))


def bracket_yaw_mounting_error(scenario: Scenario, yaw_deg: float):
    """The as-built error of a bracket mounted ``yaw_deg`` off its declared yaw: the whole L part
    turns about the flange axis, so the horn's offset turns with it (not only its roll)."""
    import numpy as np

    from raptar_twin.backends.twin import CalibrationError
    from raptar_twin.geometry import rot_z

    t = np.asarray(scenario.rig.bracket_translation_m, float)
    moved = rot_z(np.radians(yaw_deg)) @ t
    return CalibrationError(tuple(map(float, moved - t)), (float(yaw_deg), 0.0, 0.0))


def run_selftest(scenario: Scenario, *, out: str | Path | None = None, seed: int = 0,
                 day: int = 0) -> tuple[SelfTestResult, Path]:
    """Run the self-test scenario on the twin and check its peak; returns (result, run dir)."""
    from raptar_twin.campaign.run import run_campaign

    expected_direction(scenario)  # fail fast on a scenario that is no self-test
    run = run_campaign(scenario, out=out, seed=seed, day=day, rrd=False, progress=False)
    return check_run(run.run_dir), run.run_dir
