"""Sampling adequacy: does the scan grid resolve the DUT's pattern, and how well must the probe
be placed?

A field radiated from inside a sphere of radius r0 (the *minimum sphere*, centred on the scan
centre) is band-limited in angle: its spherical-wave expansion needs modes up to
N = ceil(k r0) + 10 (k = 2 pi / lambda; the +10 covers the evanescent tail, Hansen,
*Spherical Near-Field Antenna Measurements*, 1988, sec. 3.4.2), so theta and phi steps of at
most 180 / N deg sample it without aliasing. The probe must also scan outside that sphere.

Probe-position tolerances for a target amplitude error e (dB, ``[sampling] amplitude_error_db``,
e_lin = 10^(e/20) - 1) at the smallest scan radius r:

* radial: the level falls as 1/r, so a radial error dr changes it by 20 log10(1 + dr/r):
  dr <= r e_lin;
* tangential: a pattern band-limited to N modes changes by at most N |E|max per radian
  (Bernstein's inequality for trigonometric polynomials), and a tangential error ds turns the
  direction by ds / r: ds <= r e_lin / N (worst case, on the steepest slope).

The minimum sphere defaults from the DUT: with a ``[rig.dut]`` body, its farthest point (box
corner or mesh vertex) from the antenna reference point; with the lab's stock fixture, the DUT
board (``rf.dut_board_*``, the fixture's top face), the farthest corner of its ground plane.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, replace

from raptar_twin.scenario.rig_spec import DutSpec, dut_body_points_m
from raptar_twin.scenario.spec import Scenario

#: Modes beyond k r0 that carry the evanescent tail of the field (Hansen's n1 = 10).
EXTRA_MODES = 10


def dut_board_min_sphere_radius_m(scenario: Scenario) -> float:
    """Radius of the smallest sphere about the scan centre enclosing the DUT board."""
    rf = scenario.rf
    x = abs(rf.dut_board_centre_x_m) + rf.dut_board_size_x_m / 2.0
    y = abs(rf.dut_board_centre_y_m) + rf.dut_board_size_y_m / 2.0
    return math.sqrt(x * x + y * y + rf.dut_board_depth_m ** 2)


def dut_body_min_sphere_radius_m(scenario: Scenario) -> float:
    """Radius of the smallest sphere about the scan centre enclosing the ``[rig.dut]`` body."""
    return max(math.dist((0.0, 0.0, 0.0), p) for p in dut_body_points_m(scenario.rig))


def default_min_sphere(scenario: Scenario) -> tuple[float, str]:
    """(r0, where it comes from) when ``[sampling]`` does not give it."""
    if replace(scenario.rig.dut, emission=DutSpec().emission) != DutSpec():  # a body, not a signal
        return dut_body_min_sphere_radius_m(scenario), "DUT body"
    return dut_board_min_sphere_radius_m(scenario), "DUT board"


def _grid_steps_deg(scenario: Scenario) -> tuple[float, float | None]:
    """(largest phi step, largest theta step or None with one theta ring) over all shells."""
    phi = max(s.dphi_deg for s in scenario.grid.shells)
    theta_steps = [b - a for s in scenario.grid.shells
                   for a, b in zip(s.theta_deg, s.theta_deg[1:])]
    return phi, (max(theta_steps) if theta_steps else None)


@dataclass(frozen=True)
class SamplingAdequacy:
    """What the grid needs to resolve the DUT and whether it does (the ``plan`` ``sampling`` key)."""

    min_sphere_radius_m: float
    min_sphere_from: str  # "scenario" ([sampling] min_sphere_radius_m), "DUT body" or "DUT board"
    freq_hz: float
    k_r0: float
    modes: int  # N
    max_step_deg: float  # 180 / N
    grid_phi_step_deg: float
    grid_theta_step_deg: float | None
    scan_radius_m: float  # the smallest shell radius
    resolves: bool
    reason: str
    amplitude_error_db: float
    radial_tolerance_m: float
    tangential_tolerance_m: float

    def to_json_dict(self) -> dict:
        return asdict(self)


def sampling_adequacy(scenario: Scenario) -> SamplingAdequacy:
    given = scenario.sampling.min_sphere_radius_m
    r0, source = (given, "scenario") if given is not None else default_min_sphere(scenario)
    freq_hz = scenario.rf.freq_hz
    k_r0 = 2.0 * math.pi / scenario.rf.wavelength_m * r0
    modes = math.ceil(k_r0) + EXTRA_MODES
    max_step = 180.0 / modes
    phi_step, theta_step = _grid_steps_deg(scenario)
    radius = min(s.radius_m for s in scenario.grid.shells)
    coarsest = max(phi_step, theta_step or 0.0)
    problems = []
    if coarsest > max_step + 1e-9:
        problems.append(f"grid step {coarsest:g} deg > {max_step:.2f} deg (N = {modes} modes)")
    if radius <= r0:
        problems.append(f"scan radius {radius:g} m inside the minimum sphere ({r0:.4f} m)")
    e_lin = 10.0 ** (scenario.sampling.amplitude_error_db / 20.0) - 1.0
    return SamplingAdequacy(
        min_sphere_radius_m=r0, min_sphere_from=source,
        freq_hz=freq_hz, k_r0=k_r0, modes=modes, max_step_deg=max_step,
        grid_phi_step_deg=phi_step, grid_theta_step_deg=theta_step, scan_radius_m=radius,
        resolves=not problems,
        reason="; ".join(problems) if problems else
        f"grid step {coarsest:g} deg <= {max_step:.2f} deg (N = {modes} modes)",
        amplitude_error_db=scenario.sampling.amplitude_error_db,
        radial_tolerance_m=radius * e_lin, tangential_tolerance_m=radius * e_lin / modes)
