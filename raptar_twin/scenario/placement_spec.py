"""The ``[placement]`` section: how the as-built cell departs from the nominal rig (bracket,
horn roll and DUT re-seating tolerances, a manual probe station, known as-built values)."""

from __future__ import annotations

from dataclasses import dataclass

from raptar_twin.toml_table import Table


@dataclass(frozen=True)
class PlacementSpec:
    """How the as-built cell departs from the nominal rig: what the twin draws and applies to the
    *true* poses only (the controller and the reference keep the nominal rig).

    Tolerances are uniform +- bounds: the bracket's (redrawn every simulated day when
    ``bracket_error_per_day``, else drawn once for the rig), the horn's roll in its clamp and the
    DUT's re-seating on its fixture (both per day). A manual probe station places the probe by hand
    at every point: Gaussian 1-sigma errors of position, pointing (boresight tilt) and roll.
    """

    bracket_tolerance_m: float = 0.002
    bracket_tolerance_deg: float = 1.0
    bracket_error_per_day: bool = True
    # Which of the possible as-built brackets the rig has, when it is drawn once for the rig.
    bracket_seed: int = 0
    probe_roll_tolerance_deg: float = 0.0
    dut_position_tolerance_m: float = 0.0
    dut_angle_tolerance_deg: float = 0.0
    manual_position_sigma_m: float = 0.0
    manual_pointing_sigma_deg: float = 0.0
    manual_roll_sigma_deg: float = 0.0
    # Known as-built values (a calibrated profile, or a test's hidden truth) instead of draws:
    # the bracket's error (flange frame, m; Z-Y-X Euler added to the nominal angles, deg) and a
    # DUT displacement (world frame, m) on top of the day's re-seating.
    bracket_error_m: tuple[float, float, float] | None = None
    bracket_error_deg: tuple[float, float, float] | None = None
    dut_offset_m: tuple[float, float, float] = (0.0, 0.0, 0.0)

    @property
    def manual(self) -> bool:
        return (self.manual_position_sigma_m > 0 or self.manual_pointing_sigma_deg > 0
                or self.manual_roll_sigma_deg > 0)


def read_placement(t: Table) -> PlacementSpec:
    d = PlacementSpec()
    spec = PlacementSpec(
        bracket_tolerance_m=t.number("bracket_tolerance_m", d.bracket_tolerance_m, ge=0.0, le=0.02),
        bracket_tolerance_deg=t.number("bracket_tolerance_deg", d.bracket_tolerance_deg,
                                       ge=0.0, le=10.0),
        bracket_error_per_day=t.boolean("bracket_error_per_day", d.bracket_error_per_day),
        bracket_seed=int(t.number("bracket_seed", d.bracket_seed, ge=0, le=2**31 - 1,
                                  integer=True)),
        probe_roll_tolerance_deg=t.number("probe_roll_tolerance_deg", 0.0, ge=0.0, le=45.0),
        dut_position_tolerance_m=t.number("dut_position_tolerance_m", 0.0, ge=0.0, le=0.02),
        dut_angle_tolerance_deg=t.number("dut_angle_tolerance_deg", 0.0, ge=0.0, le=45.0),
        manual_position_sigma_m=t.number("manual_position_sigma_m", 0.0, ge=0.0, le=0.02),
        manual_pointing_sigma_deg=t.number("manual_pointing_sigma_deg", 0.0, ge=0.0, le=45.0),
        manual_roll_sigma_deg=t.number("manual_roll_sigma_deg", 0.0, ge=0.0, le=45.0),
        bracket_error_m=t.numbers("bracket_error_m", None, length=3, ge=-0.02, le=0.02),
        bracket_error_deg=t.numbers("bracket_error_deg", None, length=3, ge=-10.0, le=10.0),
        dut_offset_m=t.numbers("dut_offset_m", d.dut_offset_m, length=3, ge=-0.02, le=0.02),
    )
    if (spec.bracket_error_m is None) != (spec.bracket_error_deg is None):
        missing = "bracket_error_deg" if spec.bracket_error_deg is None else "bracket_error_m"
        raise t.error(missing, "a known bracket error needs both bracket_error_m and "
                      "bracket_error_deg")
    t.finish()
    return spec
