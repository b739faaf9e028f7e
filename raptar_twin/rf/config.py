"""RfConfig: every physical parameter of the synthetic RF model, with its justification.

Fields are plain float/bool/str so a scenario's ``[rf]`` table sets them by name. Values marked
"assumed" are engineering estimates chosen so the twin lands near the published levels (max P_rx
-26.3/-27.8/-29.0/-30.0 dBm at 4/5/8/15 cm, SNR ~37-44 dB); the fidelity profiles set them for a published lab.

Known limitation (documented on purpose): the model is far-field (Friis). At 4-15 cm the WR-15
horn (40 x 30 mm, 2D^2/lambda ~ 1 m) is deep in its radiating near field, where the real gain is
lower and falls off more slowly with r than 1/r^2. With the defaults the twin is ~3 dB high at
4 cm and ~4.5 dB low at 15 cm relative to the published maxima, correct at ~8 cm.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, fields

from raptar_twin.errors import ScenarioError
from raptar_twin.toml_table import Table

SPEED_OF_LIGHT_M_PER_S = 299_792_458.0
# Largest level error of an as-built chain: a DUT, mixer or cable 40 dB off its datasheet is a
# broken part, not a level error (and far beyond it the analyzer's trace overflows).
CHAIN_LEVEL_LIMIT_DB = 40.0


@dataclass(frozen=True)
class RfConfig:
    # --- carrier -------------------------------------------------------------------------------
    # DUT CW test tone: middle of the BGT60TR13C's 58-63 GHz band.
    freq_hz: float = 60.5e9

    # --- DUT transmitter (BGT60TR13C-like antenna-in-package, Tx antenna) -----------------------
    # Conducted Tx power, assumed (datasheet order of magnitude for the 60 GHz radar MMIC).
    tx_power_dbm: float = 5.5
    # Peak gain of one on-package patch incl. losses, assumed typical for AiP patches.
    dut_peak_gain_dbi: float = 6.0
    # Half-power beamwidths in the E-plane (DUT x-z plane) and H-plane (y-z plane), assumed
    # (wide patch beams; the module is specified for a ~+-40 deg field of view).
    dut_hpbw_e_deg: float = 70.0
    dut_hpbw_h_deg: float = 80.0
    # Main-beam tilt off broadside and the azimuth it tilts toward (DUT frame): the published
    # peaks are at theta 10-20 deg, not at broadside (package/ground-plane asymmetry, not modeled).
    dut_beam_tilt_deg: float = 15.0
    dut_beam_tilt_phi_deg: float = 0.0
    # Radiation behind the board / far off the beam, relative to the peak (front-to-back ratio of a
    # patch on a small ground plane is ~15-25 dB).
    dut_backlobe_db: float = -20.0
    # Optional measured/simulated DUT pattern (CSV, CST farfield ASCII, HFSS CSV) replacing the
    # built-in one; "" = built-in. Relative paths are resolved by the caller.
    dut_pattern_file: str = ""

    # --- probe (Quinstar WR-15 standard-gain horn) ---------------------------------------------
    # Aperture along the E-field (probe x) and the H-plane (probe y): 30 x 40 mm. The built-in
    # pattern is aperture theory (uniform along E, cosine along H, Huygens obliquity), no phase
    # error, so its ~27 dBi is an upper bound of the real horn's gain.
    horn_aperture_e_m: float = 0.030
    horn_aperture_h_m: float = 0.040
    probe_pattern_file: str = ""
    # Near-field coupling (rf.near_field): Kirchhoff integration over the aperture instead of Friis
    # with the far-field pattern. Off by default (the far-field model above); the fidelity profiles
    # turn it on. Flare slant lengths (aperture -> apex) set the horn's quadratic aperture phase
    # error; 0 = phase-error free (then the far-field limit equals the built-in pattern).
    near_field_enabled: bool = False
    horn_flare_e_m: float = 0.0
    horn_flare_h_m: float = 0.0

    # --- receive chain ---------------------------------------------------------------------------
    # Conversion loss of the M1971V harmonic mixer not corrected by the analyzer, assumed. (With
    # the smart mixer's stored table the PXA corrects most of it; the remainder plus the near-field
    # gain shortfall is what this term absorbs.)
    mixer_conversion_loss_db: float = 20.0
    # IF/LO cable and waveguide adapter losses, assumed.
    cable_loss_db: float = 1.5
    # Combined cross-polar discrimination of horn + DUT antenna: crossed linear polarizations still
    # couple this much (a real horn has 30-40 dB XPD; the model floor keeps crossed finite).
    cross_pol_floor_db: float = -35.0

    # --- multipath (single-bounce image reflections, fields summed coherently) ------------------
    multipath_enabled: bool = True
    # Field reflection coefficient of the tangential E at normal incidence (signed; -1 = metal):
    # bare laminate / MDF table top at 60 GHz, |Gamma| ~ 0.3.
    table_reflection_coefficient: float = -0.3
    # Absorber sheet lying on the table (its top face): typical 60 GHz absorber, -26 dB.
    table_absorber_reflection_coefficient: float = -0.05
    table_absorber_thickness_m: float = 0.01
    # Absorber sheet overhead (parallel to the table) above the work volume: its lower face,
    # above the table top, as built in assets/fixtures/absorbers.xml (clear of the arm).
    overhead_absorber_height_m: float = 1.12
    overhead_absorber_reflection_coefficient: float = -0.05

    # --- installation effects (rf.installation): scatterers the free-space reference lacks -------
    # Off by default. The DUT's ground plane is the fixture's top face (released lab geometry:
    # 40 x 35 mm, centred 2.9 mm / -2.6 mm from the antenna reference point in x / y, 2.5 mm
    # below it).
    installation_effects_enabled: bool = False
    dut_board_size_x_m: float = 0.040
    dut_board_size_y_m: float = 0.035
    dut_board_centre_x_m: float = 0.00288
    dut_board_centre_y_m: float = -0.00257
    dut_board_depth_m: float = 0.0025
    # Scale of the UTD knife-edge diffraction of the board edges (1 = perfectly conducting).
    edge_diffraction_coefficient: float = 1.0
    # Horn re-scattering toward the DUT (aperture mismatch + flange/rim) and board reflection
    # (ground plane with patches: mostly metal, Gamma ~ -0.8): the probe-DUT standing wave.
    probe_reflection_coefficient: float = 0.0
    dut_board_reflection_coefficient: float = -0.8
    # Embedded-element effect: the module's three terminated Rx patches next to the Tx patch pick
    # up and re-radiate part of its field (mutual coupling of neighbouring AiP patches at
    # 0.5-1.2 lambda: -15 to -25 dB); the isolated-antenna reference lacks it. -inf-like values
    # (<= -100 dB) switch it off.
    dut_parasitic_coupling_db: float = -100.0

    # --- as-built chain level (applied to the received power only, never to the reference) ---
    # Absolute level error of the as-built chain relative to the nominal values the reference is
    # computed with (DUT output power vs its datasheet value, harmonic-mixer conversion-loss
    # table, waveguide/cable losses): one fixed offset of one physical lab.
    chain_level_error_db: float = 0.0  # within +-CHAIN_LEVEL_LIMIT_DB

    # --- noise and drift -------------------------------------------------------------------------
    # Master switch for every random effect below (the virtual PXA also has its own switch).
    noise_enabled: bool = True
    # Displayed average noise level referred to the trace, per Hz: with RBW 1 MHz the floor is
    # -70 dBm, i.e. ~40 dB below the published peaks. Assumed for PXA + harmonic mixer.
    danl_dbm_per_hz: float = -130.0
    # DUT output drift: Ornstein-Uhlenbeck process in dB (stationary sigma, correlation time);
    # thermal drift of a radar MMIC over a scan, sized to the published 0.16-0.24 dB repeatability.
    dut_drift_sigma_db: float = 0.1
    dut_drift_tau_s: float = 1800.0
    # Analyzer + mixer amplitude instability, one draw per MAX-HOLD acquisition.
    analyzer_jitter_sigma_db: float = 0.05

    def __post_init__(self) -> None:
        problems = list(_problems(self))
        if problems:
            raise ValueError("; ".join(problems))

    @property
    def wavelength_m(self) -> float:
        return SPEED_OF_LIGHT_M_PER_S / self.freq_hz


def _problems(c: RfConfig):
    for f in fields(c):
        v = getattr(c, f.name)
        if isinstance(v, float) and not math.isfinite(v):
            yield f"{f.name} must be finite, got {v!r}"
    if c.near_field_enabled and c.probe_pattern_file:
        yield ("near_field_enabled needs the built-in aperture probe; probe_pattern_file describes "
               "only a far-field pattern")
    if not c.freq_hz > 0:
        yield f"freq_hz must be > 0, got {c.freq_hz!r}"
    if not abs(c.chain_level_error_db) <= CHAIN_LEVEL_LIMIT_DB:
        yield (f"chain_level_error_db must be within +-{CHAIN_LEVEL_LIMIT_DB:g} dB, got "
               f"{c.chain_level_error_db!r}")
    for name in ("dut_hpbw_e_deg", "dut_hpbw_h_deg"):
        if not 0 < getattr(c, name) <= 180:
            yield f"{name} must be in (0, 180] deg, got {getattr(c, name)!r}"
    if not 0 <= c.dut_beam_tilt_deg < 90:
        yield f"dut_beam_tilt_deg must be in [0, 90) deg, got {c.dut_beam_tilt_deg!r}"
    if c.dut_backlobe_db > 0:
        yield f"dut_backlobe_db must be <= 0 dB, got {c.dut_backlobe_db!r}"
    for name in ("horn_aperture_e_m", "horn_aperture_h_m", "dut_drift_tau_s", "dut_board_size_x_m",
                 "dut_board_size_y_m"):
        if not getattr(c, name) > 0:
            yield f"{name} must be > 0, got {getattr(c, name)!r}"
    for name in ("mixer_conversion_loss_db", "cable_loss_db", "table_absorber_thickness_m",
                 "horn_flare_e_m", "horn_flare_h_m", "dut_board_depth_m", "overhead_absorber_height_m", "dut_drift_sigma_db", "analyzer_jitter_sigma_db"):
        if getattr(c, name) < 0:
            yield f"{name} must be >= 0, got {getattr(c, name)!r}"
    if not 0 <= c.edge_diffraction_coefficient <= 1:
        yield f"edge_diffraction_coefficient must be in [0, 1], got {c.edge_diffraction_coefficient!r}"
    if not c.cross_pol_floor_db < 0:
        yield f"cross_pol_floor_db must be < 0 dB, got {c.cross_pol_floor_db!r}"
    for name in ("table_reflection_coefficient", "table_absorber_reflection_coefficient",
                 "overhead_absorber_reflection_coefficient", "probe_reflection_coefficient",
                 "dut_board_reflection_coefficient"):
        if not -1 <= getattr(c, name) <= 1:
            yield f"{name} must be in [-1, 1], got {getattr(c, name)!r}"


def rf_config_from_mapping(values: Mapping[str, object], file: str = "<rf>", path: str = "rf") -> RfConfig:
    """Build an RfConfig from a TOML-like table, raising ScenarioError naming the field: names
    and types through the one table validator, the physics through :class:`RfConfig` itself."""
    return rf_config_from_table(Table(file, path, dict(values)))


def rf_config_from_table(table: Table) -> RfConfig:
    """The ``[rf]`` table read by the one table validator: every key a field of RfConfig of
    the field's type; what RfConfig itself refuses names the table."""
    clean = table.plain_fields(RfConfig(), "RF parameter")
    try:
        return RfConfig(**clean)
    except ValueError as exc:
        raise ScenarioError(table.file, table.path, str(exc)) from None
