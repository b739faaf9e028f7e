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
import math
import tomllib
from collections.abc import Mapping
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

from raptar_twin.errors import ScenarioError
from raptar_twin.input_files import read_input_bytes
from raptar_twin.scenario.spec import Scenario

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
    """Read and check a calibrated profile (ScenarioError naming the file and field)."""
    path = Path(path)
    src = str(path)
    try:
        data = tomllib.loads(read_input_bytes(path, MAX_PROFILE_BYTES, field="-",
                                              what="profile file").decode("utf-8"))
    except FileNotFoundError:
        raise ScenarioError(src, "-", "no such profile file (a calibrated profile, written "
                            "by raptar-twin calibrate)") from None
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
        raise ScenarioError(src, "-", f"not a valid TOML profile file: {exc}") from None
    head = data.get("profile")
    if not isinstance(head, dict) or head.get("kind") != PROFILE_KIND:
        raise ScenarioError(src, "profile.kind", f"must be {PROFILE_KIND!r} (a profile written "
                            "by raptar-twin calibrate)")
    fingerprint = head.get("rig_fingerprint")
    if not isinstance(fingerprint, str) or not fingerprint:
        raise ScenarioError(src, "profile.rig_fingerprint", "missing")
    table = data.get("as_built", {})
    if not isinstance(table, dict):
        raise ScenarioError(src, "as_built", "must be a table")
    known = {v: k for k, v in PROFILE_KEYS.items()}
    for key in table:
        if key not in known:
            raise ScenarioError(src, f"as_built.{key}", "unknown field; valid: "
                                + ", ".join(PROFILE_KEYS.values()))
    values = AsBuilt().to_json_dict()
    for key, value in table.items():
        size = 1 if key in ("chain_level_db", "dut_pattern_scale") else 3
        items = [value] if size == 1 else value
        if not isinstance(items, list) or len(items) != size or not all(
                isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(x)
                for x in items):
            raise ScenarioError(src, f"as_built.{key}", f"must be {'a number' if size == 1 else '3 numbers'}")
        values[key] = float(value) if size == 1 else tuple(float(x) for x in value)
    if not values["dut_pattern_scale"] > 0:
        raise ScenarioError(src, "as_built.dut_pattern_scale", "must be > 0")
    as_built = AsBuilt(values["chain_level_db"], tuple(values["bracket_translation_mm"]),
                       tuple(values["bracket_rotation_deg"]), tuple(values["dut_offset_mm"]),
                       values["dut_pattern_scale"])
    groups = tuple(known[k] for k in table)
    return ProfileFile(src, fingerprint, as_built, groups, data.get("uncertainty", {}),
                       tuple(head.get("calibrated_from", ())))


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
    return apply_profile(scenario, Profile(name, "calibrated as-built values", ()),
                         extra=profile_overlay(profile, scenario))

