"""Impairment profiles: one physical description of the lab, used unchanged for every scenario.

A profile is a list of :class:`Setting` s, each a value for one scenario field (``[rf]`` =
:class:`~raptar_twin.rf.RfConfig`, ``[rig]``, ``[robot]``) with its physical justification and
the impairment it belongs to. :func:`apply_profile` overlays them on any scenario (the profile
wins over the scenario's own values for the keys it sets; nothing else changes), so a run
directory's ``scenario.toml`` is complete and ``raptar-twin run`` on it reproduces the run.
There is no per-scenario value anywhere in this module.

Two kinds of settings:

* **physics** (``group=None``): how the cell behaves, shared by the truth *and* the idealized
  reference (the near-field horn, the DUT's cross-polarization, the instrument noise floor, the
  nominal chain level). They are not impairments; the sweep never switches them off.
* **impairments** (``group`` named): what makes the measurement differ from the reference. Each
  carries its ``off`` value (the ideal), so the Monte-Carlo budget (``sweep``) can switch every
  group on alone, or all together.

``semi_anechoic_lab`` -- the automated cell of the paper (robot, bracket, absorbers, PXA):

========================  =====================================================================
group                     physical value and why
========================  =====================================================================
absorbers                 table top |Gamma| 0.3 (laminate), 10 mm pyramidal absorber on it and
                          overhead, -26 dB (|Gamma| 0.05, typical 60 GHz absorber spec)
installation              board-edge diffraction (UTD, PCB edge with dielectric: 0.5 of a
                          knife edge), the module's three terminated Rx patches re-radiating at
                          -22 dB (mutual coupling of AiP patches 0.7-1.2 lambda apart), horn
                          aperture + rim re-scattering 0.3 (VSWR 1.2 horn: 0.09, rim and
                          structural scattering on top) against the board ground plane (-0.8)
bracket                   as-built bracket within +-2 mm / +-1 deg per axis (its inspection
                          tolerance), drawn once for the rig: the same bolted bracket is used for
                          every campaign (a per-day redraw would make day-to-day repeatability
                          0.3-1 dB at 4 cm, five times the published 0.18-0.24 dB)
robot_repeatability       Panda ISO 9283 pose repeatability +-0.1 mm
polarization_alignment    horn roll in its clamp +-0.5 deg, per day (WR-15 flange pins/screws)
dut_placement             DUT re-seated daily on its fixture: +-0.5 mm in x/y, +-0.5 deg
receiver_noise            PXA + M1971V noise floor -138 dBm/Hz; see ``danl`` below (MAX HOLD of
                          thermal noise is what biases low-SNR points upward)
receiver_stability        0.12 dB (1 sigma) per acquisition: PXA amplitude repeatability plus
                          LO/IF cable flex of the mixer that rides on the moving arm
dut_output                radar MMIC output drift: 0.1 dB (1 sigma), 30 min correlation (thermal)
chain_level               as-built absolute level of the chain vs its nominal values (see below)
========================  =====================================================================

Physics (shared with the reference): the horn in its radiating near field (Kirchhoff aperture
coupling, the 30 x 40 mm aperture with the quadratic phase of an optimum standard-gain horn: slant
lengths from s = 1/4, t = 3/8, i.e. L = b^2 / (8 s lambda) = 90.8 mm (E), a^2 / (8 t lambda) =
107.6 mm (H), 25.0 dBi in the far field); the DUT patch's cross-polar discrimination of 20 dB
(typical of antenna-in-package patches; the horn's 35-40 dB does not limit it); the noise floor
``danl`` = -138 dBm/Hz, from the median of the published noise floors (-65.8/-65.0/-70.7/-74.0
dBm, i.e. MAX-HOLD trace medians at RBW 1 MHz, which sit 9.6 dB above the mean noise for a
10 000-sweep hold); the residual mixer conversion loss ``NOMINAL_CHAIN_LOSS_DB`` that puts the
median of the twin's four maximum received powers at the median of the published ones (one
number for the whole lab: an absolute level the paper does not state).

Chain level: the paper's own numbers fix a common offset between measurement and reference. With
errors e ~ (b, sigma), 1 - rho ~ sigma^2 / (2 var_ref) gives sigma from rho and the reference's
spread (~7 dB over these grids), and RMSE^2 = b^2 + sigma^2 then gives |b| = 1.33 / 1.09 / 1.25 /
1.22 dB for the four configurations: the same ~1.2 dB everywhere, the signature of an absolute
level error, not of geometry. Its sign is not fixed by |e| statistics; the twin takes the
measurement *below* the reference (the usual direction: waveguide adapters and a conversion loss
above the mixer's stored table that the nominal chain does not count, a DUT below its datasheet
typical output). The modeled mechanisms add about +0.4 dB by themselves (MAX-HOLD statistics of a
tone in noise, power added by the scatterers), so ``CHAIN_LEVEL_ERROR_DB`` = -1.65 dB gives the
mean bias of about -1.2 dB. It is one number for the lab, identified from Tables VI-VII, inside
the absolute amplitude accuracy of a PXA with an external harmonic mixer.

``manual_probe_station`` -- the paper's manual baseline: the same lab, DUT, absorbers and
instrument, but no robot and no bracket; an operator places the horn by hand at every grid point
on a printed template. Per point (Gaussian, 1 sigma): position 1.0 mm per axis (placing a 40 x 30
mm horn against pencil marks), pointing 2.0 deg per tilt axis (aiming the boresight at the DUT by
eye), roll 2.0 deg (squaring the horn's E-plane to a drawn line). The twin draws these per point
in :class:`~raptar_twin.backends.twin.TwinRobot` (the robot only carries the probe to the
nominal pose; the error is the operator's).
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from typing import Any

from raptar_twin.errors import ScenarioError, UnknownChoiceError, unknown_choice
from raptar_twin.scenario.spec import Scenario, parse_scenario

Value = float | bool | str

# Residual (uncorrected) conversion loss of the mixer chain: the one absolute-level constant.
NOMINAL_CHAIN_LOSS_DB = 8.7
# As-built chain level error (see the module docstring): measured minus nominal level.
CHAIN_LEVEL_ERROR_DB = -1.65


@dataclass(frozen=True)
class Setting:
    """One scenario field set by a profile: ``table.key = value``; ``off`` = the ideal value."""

    table: str  # "rf", "placement" or "robot"
    key: str
    value: Value
    group: str | None  # impairment group; None = physics shared with the reference
    why: str
    off: Value | None = None


@dataclass(frozen=True)
class Profile:
    name: str
    description: str
    settings: tuple[Setting, ...]

    @property
    def groups(self) -> tuple[str, ...]:
        """Impairment groups in declaration order."""
        out: list[str] = []
        for s in self.settings:
            if s.group is not None and s.group not in out:
                out.append(s.group)
        return tuple(out)

    def overlay(self, enabled: Iterable[str] | None = None) -> dict[str, dict[str, Value]]:
        """Scenario tables to merge; groups not in ``enabled`` (None = all) get their off value."""
        on = set(self.groups if enabled is None else enabled)
        unknown = on - set(self.groups)
        if unknown:
            raise UnknownChoiceError(unknown_choice("impairment", sorted(unknown)[0], self.groups))
        out: dict[str, dict[str, Value]] = {}
        for s in self.settings:
            value = s.value if s.group is None or s.group in on else s.off
            out.setdefault(s.table, {})[s.key] = value
        return out

    def table_rows(self) -> list[tuple[str, str, str, str]]:
        """(group, field, value, why) for reports."""
        return [(s.group or "physics", f"{s.table}.{s.key}", _fmt_value(s.value), s.why)
                for s in self.settings]


def _fmt_value(v: Value) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    return f"{v:g}" if isinstance(v, float) else str(v)


def _physics() -> tuple[Setting, ...]:
    return (
        Setting("rf", "near_field_enabled", True, None,
                "4-15 cm is deep in the horn's radiating near field (2 D^2 / lambda ~ 1 m)"),
        Setting("rf", "horn_flare_e_m", 0.0908, None,
                "optimum standard-gain horn, E-plane phase error s = 1/4: b^2 / (8 s lambda)"),
        Setting("rf", "horn_flare_h_m", 0.1076, None,
                "optimum standard-gain horn, H-plane phase error t = 3/8: a^2 / (8 t lambda)"),
        Setting("rf", "cross_pol_floor_db", -20.0, None,
                "antenna-in-package patch cross-pol discrimination ~20 dB (limits the horn's 35-40)"),
        Setting("rf", "mixer_conversion_loss_db", NOMINAL_CHAIN_LOSS_DB, None,
                "residual conversion loss: puts the twin's median max P_rx at the published median"),
    )


def _lab_impairments() -> tuple[Setting, ...]:
    return (
        Setting("rf", "multipath_enabled", True, "absorbers", "single-bounce table/absorber images",
                off=False),
        Setting("rf", "table_reflection_coefficient", -0.3, "absorbers",
                "laminate/MDF table top, |Gamma| ~ 0.3 at 60 GHz", off=0.0),
        Setting("rf", "table_absorber_reflection_coefficient", -0.05, "absorbers",
                "10 mm pyramidal absorber on the table, -26 dB", off=0.0),
        Setting("rf", "overhead_absorber_reflection_coefficient", -0.05, "absorbers",
                "overhead absorber sheet, -26 dB", off=0.0),
        Setting("rf", "installation_effects_enabled", True, "installation",
                "scatterers of the installed DUT and the facing horn", off=False),
        Setting("rf", "edge_diffraction_coefficient", 0.5, "installation",
                "PCB ground-plane edge with dielectric and solder mask: half a knife edge", off=0.0),
        Setting("rf", "dut_parasitic_coupling_db", -22.0, "installation",
                "terminated Rx patches 0.7-1.2 lambda from the Tx patch: -15 to -25 dB coupling",
                off=-100.0),
        Setting("rf", "probe_reflection_coefficient", 0.3, "installation",
                "horn mismatch (VSWR 1.2: 0.09) plus rim/structural scattering of the metal "
                "aperture facing the board", off=0.0),
        Setting("rf", "dut_board_reflection_coefficient", -0.8, "installation",
                "board ground plane with patches: mostly metal", off=-0.8),
        Setting("placement", "bracket_error_per_day", False, "bracket",
                "one bracket, bolted on for every campaign: its error is fixed for the rig",
                off=False),
        Setting("placement", "bracket_tolerance_m", 0.002, "bracket", "bracket inspection tolerance +-2 mm",
                off=0.0),
        Setting("placement", "bracket_tolerance_deg", 1.0, "bracket", "bracket inspection tolerance +-1 deg",
                off=0.0),
        Setting("robot", "repeatability_m", 1e-4, "robot_repeatability",
                "Panda ISO 9283 pose repeatability +-0.1 mm", off=0.0),
        Setting("placement", "probe_roll_tolerance_deg", 0.5, "polarization_alignment",
                "horn roll in its clamp after re-mating the WR-15 flange (pins + 4 screws)", off=0.0),
        Setting("placement", "dut_position_tolerance_m", 0.0005, "dut_placement",
                "DUT re-seated daily against the fixture's edges", off=0.0),
        Setting("placement", "dut_angle_tolerance_deg", 0.5, "dut_placement",
                "DUT yaw/tilt on its fixture after re-seating", off=0.0),
        Setting("rf", "danl_dbm_per_hz", -138.0, "receiver_noise",
                "median published noise floor -68.3 dBm (MAX-HOLD median at RBW 1 MHz) - 9.6 dB "
                "hold statistic - 60 dB; MAX HOLD of it biases low-SNR points up", off=-200.0),
        Setting("rf", "analyzer_jitter_sigma_db", 0.12, "receiver_stability",
                "PXA amplitude repeatability + LO/IF cable flex of the arm-mounted mixer", off=0.0),
        Setting("rf", "dut_drift_sigma_db", 0.1, "dut_output",
                "radar MMIC output drift (thermal), 1 sigma", off=0.0),
        Setting("rf", "dut_drift_tau_s", 1800.0, "dut_output", "drift correlation time 30 min",
                off=1800.0),
        Setting("rf", "chain_level_error_db", CHAIN_LEVEL_ERROR_DB, "chain_level",
                "as-built absolute level error of the chain (identified from Tables VI-VII)",
                off=0.0),
    )


def _manual_settings() -> tuple[Setting, ...]:
    keep = {"absorbers", "installation", "dut_placement", "receiver_noise", "receiver_stability",
            "dut_output", "chain_level"}
    lab = tuple(s for s in _lab_impairments() if s.group in keep)
    return lab + (
        # No robot and no bracket: the operator holds the horn (its roll/pointing is per point).
        Setting("placement", "bracket_tolerance_m", 0.0, None, "no bracket: the probe is hand-placed"),
        Setting("placement", "bracket_tolerance_deg", 0.0, None, "no bracket: the probe is hand-placed"),
        Setting("robot", "repeatability_m", 0.0, None, "no robot: placement errors below instead"),
        Setting("placement", "manual_position_sigma_m", 0.001, "manual_placement",
                "horn placed by hand against pencil marks on a printed template, per axis",
                off=0.0),
        Setting("placement", "manual_pointing_sigma_deg", 2.0, "manual_placement",
                "boresight aimed at the DUT by eye, per tilt axis", off=0.0),
        Setting("placement", "manual_roll_sigma_deg", 2.0, "manual_placement",
                "E-plane squared to a drawn line by eye", off=0.0),
    )


SEMI_ANECHOIC_LAB = Profile(
    "semi_anechoic_lab",
    "automated cell: Panda + bracket + absorbers + PXA/M1971V, as published",
    _physics() + _lab_impairments(),
)
MANUAL_PROBE_STATION = Profile(
    "manual_probe_station",
    "manual baseline: same lab and instrument, probe placed by hand at every point",
    _physics() + _manual_settings(),
)
PROFILES: dict[str, Profile] = {p.name: p for p in (SEMI_ANECHOIC_LAB, MANUAL_PROBE_STATION)}


def get_profile(name: str) -> Profile:
    try:
        return PROFILES[name]
    except KeyError:
        raise ScenarioError("<impairments>", "profile",
                            unknown_choice("profile", name, PROFILES)) from None


# --- applying a profile to a scenario -----------------------------------------------------------

def apply_profile(scenario: Scenario, profile: Profile, enabled: Iterable[str] | None = None,
                  extra: Mapping[str, Mapping[str, Value]] | None = None) -> Scenario:
    """The scenario with the profile's fields overlaid (``enabled`` groups on, the rest ideal).

    ``extra`` overlays further fields after the profile (e.g. a reduced grid for CI); the result is
    re-parsed and validated, and its ``text`` is the complete merged TOML.
    """
    import tomllib

    data = tomllib.loads(scenario.text) if scenario.text else {}
    if not data:
        raise ValueError(f"scenario {scenario.name!r} has no TOML text to overlay")
    for layer in (profile.overlay(enabled), extra or {}):
        for table, values in layer.items():
            target = data.setdefault(table, {})
            if not isinstance(target, dict):
                raise ValueError(f"{scenario.source}: {table} is not a table")
            target.update(values)
    data["description"] = f"{data.get('description', '')} [profile {profile.name}]".strip()
    return parse_scenario(dump_toml(data), scenario.source)


def dump_toml(data: Mapping[str, Any]) -> str:
    """Minimal TOML writer for scenario documents (tables, arrays of tables, scalars, arrays)."""
    lines: list[str] = []
    _dump_table(data, (), lines)
    return "\n".join(lines).strip() + "\n"


def _key(k: str) -> str:
    return k if k.replace("_", "").replace("-", "").isalnum() else _string(k)


def _string(s: str) -> str:
    out = s.replace("\\", "\\\\").replace('"', '\\"').replace("\n", "\\n").replace("\t", "\\t")
    return f'"{out}"'


def _scalar(v: Any) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        if not math.isfinite(v):
            raise ValueError(f"cannot write non-finite float {v!r} to TOML")
        return repr(v)
    if isinstance(v, str):
        return _string(v)
    if isinstance(v, list):
        return "[" + ", ".join(_scalar(x) for x in v) + "]"
    raise TypeError(f"cannot write {type(v).__name__} to TOML")


def _is_table_array(v: Any) -> bool:
    return isinstance(v, list) and bool(v) and all(isinstance(x, dict) for x in v)


def _dump_table(table: Mapping[str, Any], path: tuple[str, ...], lines: list[str]) -> None:
    for k, v in table.items():
        if not isinstance(v, dict) and not _is_table_array(v):
            lines.append(f"{_key(k)} = {_scalar(v)}")
    for k, v in table.items():
        sub = (*path, _key(k))
        if isinstance(v, dict):
            lines += ["", f"[{'.'.join(sub)}]"]
            _dump_table(v, sub, lines)
        elif _is_table_array(v):
            for item in v:
                lines += ["", f"[[{'.'.join(sub)}]]"]
                _dump_table(item, sub, lines)
