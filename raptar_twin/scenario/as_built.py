"""The as-built rig as values: what a calibration estimates and a calibrated profile file holds.

:class:`AsBuilt` is the departure of the built cell from the nominal rig, in the units the
calibration reports: the chain level (dB, measured minus nominal level), the bracket's
translation error (mm, flange frame) and rotation error (deg, added to the nominal Z-Y-X Euler
angles, as the twin's ``TwinWorld`` applies a bracket error), the DUT's position offset (mm,
world frame; a calibration fits its x and y) and the DUT pattern's beamwidth scale (1 = the
scenario's).

A calibrated profile is a TOML file (written by ``raptar-twin calibrate``)::

    [profile]
    kind = "calibrated"
    rig_fingerprint = "3f0c..."          # the rig it was fitted on (see rig_fingerprint)
    calibrated_from = ["runs/a", ...]
    [as_built]                           # only the parameters the data identified
    chain_level_db = -1.21
    bracket_translation_mm = [1.02, -0.95, 0.51]
    [uncertainty]                        # 1-sigma standard errors, for the reader
    chain_level_db = 0.012

:func:`apply_profile_file` turns it into scenario fields (``[placement] bracket_error_m`` /
``bracket_error_deg`` / ``dut_offset_m``, ``[rf] chain_level_error_db``, the DUT beamwidths):
known values replace what the twin would otherwise draw, so the draws they stand for are
switched off (a fitted DUT offset replaces the day's re-seating draw of its position). A profile
fitted on another rig is refused.
"""

from __future__ import annotations

import hashlib
import json
from collections.abc import Mapping
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

from raptar_twin.errors import ScenarioError
from raptar_twin.input_files import read_input_bytes
from raptar_twin.rf.config import CHAIN_LEVEL_LIMIT_DB
from raptar_twin.scenario.spec import Scenario
from raptar_twin.toml_table import Table, load_toml

# Parameter groups in vector order: (component names, unit).
PARAMETER_GROUPS: dict[str, tuple[tuple[str, ...], str]] = {
    "chain_level": (("chain_level_db",), "dB"),
    "bracket_translation": (("bracket_x_mm", "bracket_y_mm", "bracket_z_mm"), "mm"),
    "bracket_rotation": (("bracket_gamma_deg", "bracket_beta_deg", "bracket_alpha_deg"), "deg"),
    # In the fixture's plane only: the fixture's surface sets the DUT's height, and a height
    # offset is all but indistinguishable from the bracket's z (both move the probe radially).
    "dut_offset": (("dut_x_mm", "dut_y_mm"), "mm"),
    "dut_pattern_scale": (("dut_pattern_scale",), "1"),
}
# The profile file's [as_built] key of each group.
PROFILE_KEYS = {"chain_level": "chain_level_db", "bracket_translation": "bracket_translation_mm",
                "bracket_rotation": "bracket_rotation_deg", "dut_offset": "dut_offset_mm",
                "dut_pattern_scale": "dut_pattern_scale"}
PROFILE_KIND = "calibrated"
#: A calibrated profile is a few hundred bytes; a FIFO or a device is refused before reading.
MAX_PROFILE_BYTES = 1_000_000
# What a profile's [as_built] may hold, per key: the scenario's own bounds of the fields it
# sets ([placement] bracket_error_m / _deg and dut_offset_m, [rf] chain_level_error_db); the
# beamwidth scale keeps the DUT's beam between a fifth and five times the scenario's (the
# scaled beamwidths are checked again against the scenario's own range when applied).
PROFILE_RANGES: dict[str, tuple[float, float]] = {
    "chain_level_db": (-CHAIN_LEVEL_LIMIT_DB, CHAIN_LEVEL_LIMIT_DB),
    "bracket_translation_mm": (-20.0, 20.0),
    "bracket_rotation_deg": (-10.0, 10.0),
    "dut_offset_mm": (-20.0, 20.0),
    "dut_pattern_scale": (0.2, 5.0),
}
# A standard error beyond any parameter's range says nothing: larger values are no estimate.
MAX_STANDARD_ERROR = 1e3


@dataclass(frozen=True)
class AsBuilt:
    """As-built departures from the nominal rig (see the module docstring)."""

    chain_level_db: float = 0.0
    bracket_translation_mm: tuple[float, float, float] = (0.0, 0.0, 0.0)
    bracket_rotation_deg: tuple[float, float, float] = (0.0, 0.0, 0.0)
    dut_offset_mm: tuple[float, float, float] = (0.0, 0.0, 0.0)
    dut_pattern_scale: float = 1.0

    def vector(self) -> list[float]:
        """All parameters in PARAMETER_GROUPS order."""
        return [self.chain_level_db, *self.bracket_translation_mm, *self.bracket_rotation_deg,
                *self.dut_offset_mm, self.dut_pattern_scale]

    @classmethod
    def from_vector(cls, v) -> AsBuilt:
        v = [float(x) for x in v]
        return cls(v[0], tuple(v[1:4]), tuple(v[4:7]), tuple(v[7:10]), v[10])

    def to_json_dict(self) -> dict:
        return {"chain_level_db": self.chain_level_db,
                "bracket_translation_mm": list(self.bracket_translation_mm),
                "bracket_rotation_deg": list(self.bracket_rotation_deg),
                "dut_offset_mm": list(self.dut_offset_mm),
                "dut_pattern_scale": self.dut_pattern_scale}


def parameter_names(groups=tuple(PARAMETER_GROUPS)) -> list[str]:
    return [name for g in groups for name in PARAMETER_GROUPS[g][0]]


# Where each group's components sit in AsBuilt.vector().
GROUP_INDEX: dict[str, tuple[int, ...]] = {
    "chain_level": (0,), "bracket_translation": (1, 2, 3), "bracket_rotation": (4, 5, 6),
    "dut_offset": (7, 8), "dut_pattern_scale": (10,)}


def scenario_as_built(scenario: Scenario) -> AsBuilt:
    """The as-built values a scenario states explicitly (a calibrated profile, a test's truth);
    drawn tolerances are not values and are not included."""
    p = scenario.placement
    t = p.bracket_error_m or (0.0, 0.0, 0.0)
    e = p.bracket_error_deg or (0.0, 0.0, 0.0)
    return AsBuilt(scenario.rf.chain_level_error_db, tuple(1e3 * x for x in t), tuple(e),
                   tuple(1e3 * x for x in p.dut_offset_m))


def rig_fingerprint(scenario: Scenario) -> str:
    """What makes two runs the same rig: the parsed rig (robot mount, bracket, sphere centre,
    riser, DUT fixture and body, objects, probe), hashed canonically, so the same rig written
    differently (a default spelled out) has the same fingerprint."""
    rig = asdict(scenario.rig)
    if rig["dut"]["emission"]["kind"] == "cw":  # a CW DUT's rig hashes as before emissions existed
        del rig["dut"]["emission"]
    blob = json.dumps(rig, sort_keys=True, separators=(",", ":"), default=str)
    return hashlib.sha256(blob.encode("utf-8")).hexdigest()[:16]


@dataclass(frozen=True)
class ProfileFile:
    """A calibrated profile read back: the values it sets and the rig it belongs to."""

    path: str
    rig_fingerprint: str
    as_built: AsBuilt
    groups: tuple[str, ...]  # the parameter groups it sets
    uncertainty: Mapping[str, Any] = field(default_factory=dict)
    calibrated_from: tuple[str, ...] = ()


def profile_document(as_built: AsBuilt, groups, fingerprint: str, *,
                     uncertainty: Mapping[str, Any], calibrated_from, created_utc: str,
                     notes=()) -> dict:
    """The TOML document of a calibrated profile (only ``groups`` go into [as_built])."""
    values = as_built.to_json_dict()
    doc = {"profile": {"kind": PROFILE_KIND, "rig_fingerprint": fingerprint,
                       "created_utc": created_utc,
                       "calibrated_from": [str(r) for r in calibrated_from]},
           "as_built": {PROFILE_KEYS[g]: values[PROFILE_KEYS[g]] for g in groups}}
    if notes:
        doc["profile"]["notes"] = list(notes)
    if uncertainty:
        doc["uncertainty"] = dict(uncertainty)
    return doc


def load_profile_file(path: str | Path) -> ProfileFile:
    """Read and check a calibrated profile: every value typed and in :data:`PROFILE_RANGES`, an
    ``[as_built]`` that sets at least one parameter (ScenarioError naming the profile file and
    the field otherwise)."""
    path = Path(path)
    src = str(path)
    try:
        text = read_input_bytes(path, MAX_PROFILE_BYTES, field="-",
                                what="profile file").decode("utf-8")
    except FileNotFoundError:
        raise ScenarioError(src, "-", "no such profile file (a calibrated profile, written "
                            "by raptar-twin calibrate)") from None
    except UnicodeDecodeError as exc:
        raise ScenarioError(src, "-", f"not UTF-8 text: {exc.reason}") from None
    except OSError as exc:
        raise ScenarioError(src, "-", f"cannot read: {exc.strerror or exc}") from None
    root = Table(src, "", load_toml(text, src, "profile file"))
    head = root.table("profile")
    if head.get("kind", None) != PROFILE_KIND:
        raise head.error("kind", f"must be {PROFILE_KIND!r} (a profile written by raptar-twin "
                         "calibrate)")
    fingerprint = head.get("rig_fingerprint", None)
    if not isinstance(fingerprint, str) or not fingerprint:
        raise head.error("rig_fingerprint", "missing")
    head.string("created_utc", "")
    calibrated_from = _strings(head, "calibrated_from")
    _strings(head, "notes")
    head.finish()
    if not root.has("as_built"):
        raise root.error("as_built", "missing: a calibrated profile sets the as-built values "
                         "its calibration identified")
    values, groups = _as_built_values(root.table("as_built"))
    uncertainty = _uncertainty(root.table("uncertainty"))
    root.finish()
    as_built = AsBuilt(values["chain_level_db"], tuple(values["bracket_translation_mm"]),
                       tuple(values["bracket_rotation_deg"]), tuple(values["dut_offset_mm"]),
                       values["dut_pattern_scale"])
    return ProfileFile(src, fingerprint, as_built, groups, uncertainty, calibrated_from)


def _strings(table: Table, key: str) -> tuple[str, ...]:
    value = table.get(key, [])
    if not isinstance(value, list) or not all(isinstance(v, str) for v in value):
        raise table.error(key, "must be an array of strings")
    return tuple(value)


def _as_built_values(table: Table) -> tuple[dict[str, Any], tuple[str, ...]]:
    """The [as_built] table's values over the defaults, each in its range, and the groups it
    sets (in the table's order)."""
    known = {v: k for k, v in PROFILE_KEYS.items()}
    for key in table.data:
        if key not in known:
            raise table.error(key, "unknown field; valid: " + ", ".join(PROFILE_KEYS.values()))
    if not table.data:
        raise table.error("<table>", "empty: a calibrated profile sets at least one parameter")
    values = AsBuilt().to_json_dict()
    for key in table.data:
        low, high = PROFILE_RANGES[key]
        if key in ("chain_level_db", "dut_pattern_scale"):
            value = table.number(key, ge=low, le=high)
        else:
            value = table.numbers(key, length=3, ge=low, le=high)
        if key == "dut_pattern_scale" and not value > 0:
            raise table.error(key, f"must be > 0, got {value!r}")
        values[key] = value
    return values, tuple(known[k] for k in table.data)


def _uncertainty(table: Table) -> dict[str, float]:
    """The [uncertainty] table: a 1-sigma standard error (>= 0) per fitted component."""
    names = parameter_names()
    out = {}
    for key in table.data:
        if key not in names:
            raise table.error(key, "unknown parameter; valid: " + ", ".join(names))
        out[key] = table.number(key, ge=0.0, le=MAX_STANDARD_ERROR)
    return out


def check_same_rig(scenario: Scenario, profile: ProfileFile, what: str) -> None:
    """Refuse a profile fitted on another rig than ``scenario``'s (``what`` names the scenario)."""
    mine = rig_fingerprint(scenario)
    if mine != profile.rig_fingerprint:
        raise ScenarioError(profile.path, "profile.rig_fingerprint",
                            f"calibrated on a different rig ({profile.rig_fingerprint}) than "
                            f"{what} ({mine}); calibrate on runs of this rig")


def profile_overlay(profile: ProfileFile, scenario: Scenario) -> dict[str, dict[str, Any]]:
    """Scenario fields that make the twin's cell the profile's as-built cell."""
    a = profile.as_built
    placement: dict[str, Any] = {}
    rf: dict[str, Any] = {}
    if {"bracket_translation", "bracket_rotation"} & set(profile.groups):
        placement["bracket_error_m"] = [x * 1e-3 for x in a.bracket_translation_mm]
        placement["bracket_error_deg"] = list(a.bracket_rotation_deg)
    if "dut_offset" in profile.groups:
        placement["dut_offset_m"] = [x * 1e-3 for x in a.dut_offset_mm]
        placement["dut_position_tolerance_m"] = 0.0  # the fitted offset is the DUT's position
    if "chain_level" in profile.groups:
        rf["chain_level_error_db"] = a.chain_level_db
    if "dut_pattern_scale" in profile.groups:
        rf["dut_hpbw_e_deg"] = scenario.rf.dut_hpbw_e_deg * a.dut_pattern_scale
        rf["dut_hpbw_h_deg"] = scenario.rf.dut_hpbw_h_deg * a.dut_pattern_scale
    return {k: v for k, v in (("placement", placement), ("rf", rf)) if v}


def apply_profile_file(scenario: Scenario, profile: ProfileFile | str | Path) -> Scenario:
    """``scenario`` with a calibrated profile's as-built values (refused for another rig)."""
    from raptar_twin.scenario.impairments import Profile, apply_profile

    if not isinstance(profile, ProfileFile):
        profile = load_profile_file(profile)
    check_same_rig(scenario, profile, f"scenario {scenario.name!r}")
    name = f"calibrated {Path(profile.path).name}"
    try:
        return apply_profile(scenario, Profile(name, "calibrated as-built values", ()),
                             extra=profile_overlay(profile, scenario))
    except ScenarioError as exc:  # a value the scenario refuses is the profile's mistake
        raise ScenarioError(profile.path, "as_built", f"makes scenario {scenario.name!r} "
                            f"invalid: {exc.field}: {exc.problem}") from None

