"""TOML scenario -> validated, frozen :class:`Scenario`.

Every problem is reported as one :class:`~raptar_twin.errors.ScenarioError` naming the file,
the dotted field path (``grid.shells[0].radius_m``) and what is wrong; unknown keys are
rejected too, so a typo never silently falls back to a default.
"""

from __future__ import annotations

import hashlib
import math
import re
import tomllib
from collections.abc import Mapping
from dataclasses import dataclass, field, replace
from importlib import resources
from pathlib import Path
from typing import Any

from raptar_twin.analyzer_limits import (
    MIXER_BANDS_HZ,
    POWER_SOURCES,
    RBW_RANGE_HZ,
    REFERENCE_LEVEL_RANGE_DBM,
    SPAN_RANGE_HZ,
    SWEEP_POINTS_RANGE,
    VBW_RANGE_HZ,
)
from raptar_twin.arm import HOME_Q_RAD
from raptar_twin.arm import PROFILES as ROBOT_PROFILES
from raptar_twin.errors import ScenarioError, unknown_choice
from raptar_twin.records import CO_POLARIZATION, POLARIZATIONS
from raptar_twin.rf.config import RfConfig, rf_config_from_mapping


def scenario_text_hash(text: str) -> str:
    """SHA-256 (hex) of the exact scenario text (UTF-8, no newline normalization): the identity a
    run directory is bound to."""
    return hashlib.sha256(text.encode("utf-8")).hexdigest()


# The DUT is measured through an external harmonic mixer: its centre lies in one of their bands.
MIXED_RANGE_HZ = (min(lo for lo, _ in MIXER_BANDS_HZ.values()),
                  max(hi for _, hi in MIXER_BANDS_HZ.values()))
_REQUIRED = object()
#: A scenario name becomes a path component (runs/<name>-<UTC>, baselines): no separators,
#: no leading dot, no whitespace or control characters.
SCENARIO_NAME_RE = re.compile(r"[A-Za-z0-9][A-Za-z0-9._-]{0,79}")
#: The largest grid a scenario may declare (the 13-radius campaign has 1440 points).
MAX_POINTS = 100_000
#: Cell geometry bounds (robot base frame, m): Panda's published 855 mm reach from the shoulder
#: (joint 2, 0.333 m above the base), plus bracket and horn; no point of the cell beyond 2 m.
SHOULDER_M = (0.0, 0.0, 0.333)
PANDA_REACH_M = 0.855
TOOL_REACH_M = 0.25
CELL_EXTENT_M = 2.0
#: Integers beyond this many bits are no physical quantity (and overflow a float).
MAX_INTEGER_BITS = 64
#: A scenario file is a few kB; anything larger (or endless, like /dev/zero) is refused unread.
MAX_SCENARIO_BYTES = 1_000_000

SCAN_ORDERS = ("rows", "serpentine", "optimized")
IK_SELECTIONS = ("least_motion", "max_clearance")
# The geometric OMPL planners a scenario may name (every one the ompl 2.0.1 wheel binds; EST, SBL,
# LazyPRM*, ... are not bound). raptar_twin.motion.joint_planner maps the names to OMPL classes.
PLANNER_NAMES = (
    "RRTConnect", "RRT", "RRTstar", "InformedRRTstar", "SORRTstar", "AORRTC", "BITstar",
    "PRM", "PRMstar", "FMT", "BFMT", "KPIECE1", "BKPIECE1", "LBKPIECE1",
)

def resolve_planner_name(name: str) -> str:
    """The canonical planner name (case-insensitive match) or ValueError listing the choices."""
    by_lower = {n.lower(): n for n in PLANNER_NAMES}
    if name.lower() not in by_lower:
        raise ValueError(unknown_choice("planner", name, PLANNER_NAMES))
    return by_lower[name.lower()]


# Released lab script facts (robot base frame, metres).
# The sphere centre is the home flange (x, y) at z = 0.125 m (DUT on the table).
HOME_FLANGE_XY_M = (0.43712, 0.17257)
DUT_FIXTURE_CENTER_M = (0.44, 0.17, 0.07)


@dataclass(frozen=True)
class Shell:
    """One radius of the scan: every (phi, theta) on it."""

    radius_m: float
    dphi_deg: float
    theta_deg: tuple[float, ...]


@dataclass(frozen=True)
class RefineSpec:
    """``[grid.refine]``: after the base grid, points added one at a time by bisecting grid
    cells where the measured pattern is least well predicted by its neighbours (leave-one-out
    error of a smooth interpolant), until every measured point is predicted within
    ``target_db`` or ``budget_points`` were added. Added points lie on the grid's lattice
    bisected ``levels`` times (cell edges and centres, theta between adjacent rings)."""

    budget_points: int
    target_db: float
    levels: int = 2


@dataclass(frozen=True)
class GridSpec:
    shells: tuple[Shell, ...]
    # "rows": phi ascending on every ring; "serpentine": alternate; "optimized": indexed as
    # serpentine, visited in a motion-optimal order (campaign.order)
    order: str = "serpentine"
    phi_start_deg: float = 0.0
    refine: RefineSpec | None = None  # None: the base grid only
    # Probe polarizations measured at every point ("theta" first: the co-polar reading).
    polarizations: tuple[str, ...] = (CO_POLARIZATION,)

    @property
    def point_count(self) -> int:
        """Grid points over all shells (without building them)."""
        return sum(round(360.0 / s.dphi_deg) * len(s.theta_deg) for s in self.shells)


OBJECT_SHAPES = ("box", "cylinder", "sphere", "mesh")
#: Where an object's position and roll-pitch-yaw are given: the robot base frame, or the DUT
#: antenna frame (the sphere centre, axes parallel to the base; such an object moves with the DUT).
OBJECT_FRAMES = ("base", "dut")
#: What an object is to the RF model: nothing, an absorber (a low reflection coefficient) or a
#: reflector with its own coefficient.
RF_ROLES = ("none", "absorber", "reflector")
#: A typical 60-110 GHz pyramidal absorber reflects -26 dB (the cell's own sheets use it too).
ABSORBER_REFLECTION_COEFFICIENT = -0.05
DUT_SHAPES = ("box", "mesh")
#: How the DUT is held: on the table, on the riser (any height), or by a declared rig object.
DUT_MOUNTS = ("table", "riser", "object")
DUT_SIZE_M = (0.04, 0.035, 0.105)  # released lab script: the DUT fixture box


@dataclass(frozen=True)
class MeshRef:
    """A mesh file a scenario names: resolved path, unit scale and content hash (the hash keys the
    compiled-scene cache, so an edited file is never served stale)."""

    path: str
    scale: float = 1.0
    sha256: str = ""
    name: str = ""  # as the scenario writes it (a run directory copies relative ones beside it)

    def load(self):
        from raptar_twin.scenario.meshes import read_mesh

        return read_mesh(Path(self.path), self.scale)


@dataclass(frozen=True)
class RigObject:
    """One ``[[rig.objects]]`` entry: extra collision geometry of the cell (a bumper fascia, a
    drone arm, a cable tray, a second fixture).

    Sizes are full extents (box ``size_m``), cylinder ``radius_m`` and ``length_m`` along its own
    z, sphere ``radius_m``; a mesh is ``mesh`` (STL or OBJ) scaled by ``mesh_scale`` (0.001 for a
    file in mm) with its own origin at ``position_m``. ``as_built_only``: the object exists in the
    twin's as-built world only (something the lab did not know about): the planner does not see
    it, the twin's physics does.
    """

    name: str
    shape: str
    size_m: tuple[float, float, float] = (0.0, 0.0, 0.0)
    radius_m: float = 0.0
    length_m: float = 0.0
    mesh: MeshRef | None = None
    position_m: tuple[float, float, float] = (0.0, 0.0, 0.0)
    rpy_deg: tuple[float, float, float] = (0.0, 0.0, 0.0)  # roll (x), pitch (y), yaw (z)
    frame: str = "base"
    as_built_only: bool = False
    rf_role: str = "none"
    reflection_coefficient: float = 0.0

    @property
    def geom_name(self) -> str:
        """The geom's name in the compiled cell (collision messages name it)."""
        return f"objects/{self.name}"


@dataclass(frozen=True)
class DutSpec:
    """The DUT's body (``[rig.dut]``): a box of ``size_m`` (full extents) or a mesh, centred on the
    rig's ``dut_fixture_center_m``; ``mount`` says what holds it (``object``: the rig object
    named ``mount_object``)."""

    shape: str = "box"
    size_m: tuple[float, float, float] = DUT_SIZE_M
    mesh: MeshRef | None = None
    mount: str = "table"
    mount_object: str = ""


@dataclass(frozen=True)
class RigSpec:
    """Nominal rig: what the lab believes was built."""

    riser: bool = False
    riser_height_m: float = 0.1
    dut_fixture_center_m: tuple[float, float, float] = DUT_FIXTURE_CENTER_M
    # Antenna reference point (sphere centre) with the DUT on the table; the riser lifts it.
    antenna_reference_m: tuple[float, float, float] = (*HOME_FLANGE_XY_M, 0.125)
    bracket_euler_deg: tuple[float, float, float] = (-100.0, 0.0, 0.0)  # gamma, beta, alpha (Z-Y-X)
    bracket_translation_m: tuple[float, float, float] = (0.035, -0.035, 0.05)
    absorbers: bool = True
    corner_reflector: bool = False
    dut: DutSpec = DutSpec()
    objects: tuple[RigObject, ...] = ()
    probe: ProbeSpec = field(default_factory=lambda: ProbeSpec())  # the [probe] table

    @property
    def lift_m(self) -> float:
        return self.riser_height_m if self.riser else 0.0

    @property
    def sphere_centre_m(self) -> tuple[float, float, float]:
        x, y, z = self.antenna_reference_m
        return (x, y, z + self.lift_m)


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


@dataclass(frozen=True)
class RobotSpec:
    profile: str = "panda"
    scaling: float = 0.05  # velocity/acceleration/jerk scaling (the lab runs at 5-10 %)
    home_q_rad: tuple[float, ...] = HOME_Q_RAD
    repeatability_m: float = 1e-4  # Panda ISO 9283 pose repeatability, +-0.1 mm
    # The live safety shadow stops a hardware motion closer than this to the environment.
    # Planning keeps ik.min_clearance_m; the difference absorbs tracking error between the plan
    # and the measured arm, so a motion planned at the clearance boundary is not stopped.
    safety_clearance_m: float = 1e-3


@dataclass(frozen=True)
class IKSpec:
    selection: str = "least_motion"
    min_clearance_m: float = 0.002
    sigma_min: float = 0.01  # smallest singular value of the 6x7 Jacobian accepted
    q7_samples: int = 24  # q7 sweep resolution for the analytic enumeration


@dataclass(frozen=True)
class PlanningSpec:
    planner: str = "RRTConnect"
    timeout_s: float = 2.0


#: How long the analyzer holds at a point: "fixed" = ``dwell_s``; "adaptive" = until the MAX-HOLD
#: reading has converged (``dwell_min_s`` .. ``dwell_max_s``, see ``ConvergedDwell``).
DWELL_MODES = ("fixed", "adaptive")
#: The fields only an adaptive dwell reads (refused with a fixed one: they would be ignored).
ADAPTIVE_DWELL_FIELDS = ("dwell_min_s", "dwell_max_s", "dwell_tolerance_db", "dwell_stable_reads",
                         "dwell_poll_s")


@dataclass(frozen=True)
class AcquisitionSpec:
    dwell_s: float = 20.0
    dwell: str = "fixed"
    dwell_min_s: float = 1.0
    dwell_max_s: float = 20.0
    dwell_tolerance_db: float = 0.05  # largest growth of P_rx per trace read that counts as flat
    dwell_stable_reads: int = 3  # consecutive flat trace reads that end the dwell
    dwell_poll_s: float = 0.25  # trace read interval (a 1001-point trace transfer takes ~10 ms)
    center_freq_hz: float = 60.5e9
    span_hz: float = 20e6
    rbw_hz: float = 1e6
    vbw_hz: float = 1e6
    sweep_points: int = 1001
    reference_level_dbm: float = -10.0
    power_min_dbm: float = -90.0  # link-budget bounds for the validity check
    power_max_dbm: float = -10.0
    #: A reading less than this far above the analyzer's noise-floor estimate is no signal (a
    #: DUT that stopped transmitting); None: not checked (deep nulls sit at the floor).
    min_snr_db: float | None = None
    timeout_s: float = 10.0
    power_from: str = "trace"  # "trace": the fetched trace's peak; "marker": marker 1 peak search

    @property
    def adaptive(self) -> bool:
        return self.dwell == "adaptive"


@dataclass(frozen=True)
class ProbeSpec:
    """The probe (``[probe]``): a pyramidal horn on a rectangular waveguide and its external
    harmonic mixer.

    Horn: aperture ``aperture_e_m`` (along the E-field, probe x) by ``aperture_h_m`` (H-plane,
    probe y), flaring back over ``length_m`` to a square ``throat_m`` (the waveguide flange);
    the aperture centre is the probe frame. ``band_hz``: the waveguide's operating band;
    ``mixer_band``: the PXA external-mixer band (analyzer_limits.MIXER_BANDS_HZ). The mixer body is
    a box of ``mixer_size_m`` (full extents) at ``mixer_position_m`` in the flange frame, yawed
    like the bracket arm it sits on. The L-shaped bracket is two boxes in the flange frame, both
    yawed -45 deg: a plate (``bracket_plate_*``) on the flange and an arm (``bracket_arm_*``) that
    carries horn and mixer; sizes are full extents. (Where the horn aperture sits relative to the
    flange is the rig's ``bracket_euler_deg`` / ``bracket_translation_m``.)
    """

    band: str = "WR-15"
    band_hz: tuple[float, float] = (50e9, 75e9)
    mixer_band: str = "V"
    aperture_e_m: float = 0.030
    aperture_h_m: float = 0.040
    length_m: float = 0.040
    throat_m: float = 0.019
    mixer_size_m: tuple[float, float, float] = (0.03, 0.02, 0.025)
    mixer_position_m: tuple[float, float, float] = (0.067, -0.067, 0.0225)
    bracket_plate_size_m: tuple[float, float, float] = (0.078, 0.05, 0.01)
    bracket_plate_position_m: tuple[float, float, float] = (0.0045, -0.0045, 0.005)
    bracket_arm_size_m: tuple[float, float, float] = (0.08, 0.065, 0.1)
    bracket_arm_position_m: tuple[float, float, float] = (0.06, -0.06, -0.04)


#: Shipped horn + mixer presets by waveguide: the lab's Quinstar WR-15 / M1971V (V band), and
#: E- and W-band standard-gain horns (~25 dBi at mid band) with the M1971E / M1971W mixers.
PROBE_PRESETS: dict[str, ProbeSpec] = {
    "WR-15": ProbeSpec(),
    "WR-12": ProbeSpec("WR-12", (60e9, 90e9), "E", 0.024, 0.032, 0.036, 0.015),
    "WR-10": ProbeSpec("WR-10", (75e9, 110e9), "W", 0.020, 0.026, 0.030, 0.013),
}


#: Metrics of a run summary that ``[expect]`` may bound two-sided: ``metric = [low, high]``.
BAND_METRICS = ("mae_db", "rmse_db", "pearson", "max_prx_dbm", "peak_theta_deg", "peak_phi_deg",
                "estimated_lab_s")


@dataclass(frozen=True)
class BaselineTolerances:
    """How far a run may drift from an accepted baseline run of the same scenario
    (``[expect.baseline]``): per-point power difference, MAE and rho drift, coverage drop."""

    power_diff_db_max: float = 0.5
    mae_drift_db_max: float = 0.1
    pearson_drift_max: float = 0.002
    coverage_drop_max: float = 0.0


@dataclass(frozen=True)
class ExpectSpec:
    """CI regression bands for a scenario run on the twin (None / absent: not checked).

    ``bands``: two-sided (metric, low, high) for :data:`BAND_METRICS`, derived from the spread
    over noise seeds (``raptar-twin check --suggest``); ``coverage_min`` and ``repeat_mae_db_max``
    are one-sided by nature.
    """

    coverage_min: float | None = None
    repeat_mae_db_max: float | None = None
    bands: tuple[tuple[str, float, float], ...] = ()
    baseline: BaselineTolerances = BaselineTolerances()

    def band(self, metric: str) -> tuple[float, float] | None:
        return next(((lo, hi) for m, lo, hi in self.bands if m == metric), None)

    def judge(self, summary: Mapping[str, Any]) -> list[tuple[str, Any, str, bool]]:
        """(metric, value, band, holds) for the coverage floor and every two-sided band, judged
        on a run summary (the ``run --json`` keys). The repeat-scan band needs a second run and
        is judged by the check study."""
        rows = []
        if self.coverage_min is not None:
            value = summary.get("coverage")
            rows.append(("coverage", value, f">= {self.coverage_min:g}",
                         value is not None and value >= self.coverage_min))
        for metric, low, high in self.bands:
            value = summary.get(metric)
            rows.append((metric, value, f"[{low:g}, {high:g}]",
                         value is not None and low <= value <= high))
        return rows

    def violations(self, summary: Mapping[str, Any]) -> list[str]:
        """One line per band the run summary breaks (empty: every declared band holds)."""
        return [f"{metric} {value} outside {band}"
                for metric, value, band, ok in self.judge(summary) if not ok]


@dataclass(frozen=True)
class FaultSpec:
    """Faults the twin injects to rehearse a lab day (``[faults]``); point indices in scan order.

    Each fault fires once per run, on the first attempt at its point (a retried or resumed point
    is not hit again). ``reflex_*``: the arm stops half-way through the motion to the point and
    needs ``reflex_recovery_s`` of automatic error recovery; ``reflex_probability`` adds random
    reflexes per point, drawn from (seed, point). ``lost_link_at``: the robot link drops before
    the motion, which stops the scan (resume it). ``analyzer_stall_at``: the analyzer does not
    answer for ``analyzer_stall_s`` (wall time; a stall beyond the acquisition timeout is an
    instrument fault). ``garbled_trace_at``: one malformed trace. ``dut_off_at``: the DUT stops
    transmitting for ``dut_off_s`` of lab time from the start of that point's acquisition.
    """

    reflex_at: tuple[int, ...] = ()
    reflex_probability: float = 0.0
    reflex_recovery_s: float = 3.0
    lost_link_at: tuple[int, ...] = ()
    analyzer_stall_at: tuple[int, ...] = ()
    analyzer_stall_s: float = 2.0
    garbled_trace_at: tuple[int, ...] = ()
    dut_off_at: tuple[int, ...] = ()
    dut_off_s: float = 60.0

    @property
    def robot_faults(self) -> bool:
        return bool(self.reflex_at or self.reflex_probability or self.lost_link_at)

    @property
    def analyzer_faults(self) -> bool:
        return bool(self.analyzer_stall_at or self.garbled_trace_at or self.dut_off_at)

    @property
    def any(self) -> bool:
        return self.robot_faults or self.analyzer_faults


@dataclass(frozen=True)
class RecoverySpec:
    """How the scan controller recovers (``[recovery]``).

    ``point_attempts``: tries per point when a fault can be recovered (a reflex after the
    robot's automatic error recovery, an analyzer timeout or malformed trace after a new
    connection); then the scan stops with the journal intact. ``reacquire_invalid``: times a
    reading outside the link-budget bounds is taken again after ``reacquire_wait_s`` (a DUT that
    stopped transmitting for a while) before it is journaled as invalid; 0 journals it at once.
    """

    point_attempts: int = 3
    reacquire_invalid: int = 0
    reacquire_wait_s: float = 30.0


@dataclass(frozen=True)
class SamplingSpec:
    """What the angular grid must resolve (``[sampling]``): the DUT's minimum-sphere radius (the
    smallest sphere about the scan centre enclosing what radiates; None: the DUT board of the
    fixture, see ``scenario.sampling``) and the amplitude error the probe position may cause."""

    min_sphere_radius_m: float | None = None
    amplitude_error_db: float = 0.1


@dataclass(frozen=True)
class AnalysisSpec:
    """How a run is analysed (``[analysis]``): ``convergence_threshold_db`` is the MAE of the
    peak-normalized difference between adjacent radii below which the distribution counts as
    no longer changing (``analysis.convergence``)."""

    convergence_threshold_db: float = 0.5


@dataclass(frozen=True)
class Scenario:
    name: str
    description: str
    grid: GridSpec
    rig: RigSpec = RigSpec()
    placement: PlacementSpec = PlacementSpec()
    robot: RobotSpec = RobotSpec()
    ik: IKSpec = IKSpec()
    planning: PlanningSpec = PlanningSpec()
    acquisition: AcquisitionSpec = AcquisitionSpec()
    rf_overrides: tuple[tuple[str, Any], ...] = ()  # the [rf] table as written
    rf: RfConfig = RfConfig()  # the [rf] table, validated and typed
    expect: ExpectSpec = ExpectSpec()
    faults: FaultSpec = FaultSpec()
    recovery: RecoverySpec = RecoverySpec()
    sampling: SamplingSpec = SamplingSpec()
    analysis: AnalysisSpec = AnalysisSpec()
    source: str = "<memory>"
    text: str = field(default="", repr=False)

    @property
    def hash(self) -> str:
        return scenario_text_hash(self.text)

    @property
    def probe(self) -> ProbeSpec:
        """The probe (``[probe]``); it rides on the rig, so every scene built from the rig has it."""
        return self.rig.probe

    @property
    def meshes(self) -> tuple[MeshRef, ...]:
        """Every mesh file the scenario names (DUT body and objects)."""
        refs = [self.rig.dut.mesh] + [o.mesh for o in self.rig.objects]
        return tuple(r for r in refs if r is not None)

    @property
    def base_dir(self) -> Path:
        """Where relative paths in the scenario (pattern files) are resolved."""
        return Path(self.source).parent


class _Table:
    """Typed, path-aware reader over one TOML table; rejects keys it was never asked for."""

    def __init__(self, file: str, path: str, data: Any) -> None:
        self.file, self.path = file, path
        if not isinstance(data, dict):
            raise ScenarioError(file, path or "<root>", f"must be a table, got {_type(data)}")
        self.data = data
        self.seen: set[str] = set()

    def _name(self, key: str) -> str:
        return f"{self.path}.{key}" if self.path else key

    def error(self, key: str, problem: str) -> ScenarioError:
        return ScenarioError(self.file, self._name(key), problem)

    def _get(self, key: str, default: Any) -> Any:
        self.seen.add(key)
        if key not in self.data:
            if default is _REQUIRED:
                raise self.error(key, "missing required field")
            return default
        return self.data[key]

    def has(self, key: str) -> bool:
        return key in self.data

    def number(self, key, default=_REQUIRED, *, gt=None, ge=None, le=None, lt=None, integer=False):
        value = self._get(key, default)
        if value is default and key not in self.data:
            return value
        return self._check_number(key, value, gt=gt, ge=ge, le=le, lt=lt, integer=integer)

    def _check_number(self, key, value, *, gt=None, ge=None, le=None, lt=None, integer=False):
        kind = "an integer" if integer else "a number"
        ok_types = (int,) if integer else (int, float)
        if isinstance(value, bool) or not isinstance(value, ok_types):
            raise self.error(key, f"must be {kind}, got {_type(value)} {value!r}")
        if isinstance(value, int) and value.bit_length() > MAX_INTEGER_BITS:
            raise self.error(key, f"must be a number of sensible size, got an integer of "
                             f"{value.bit_length()} bits")
        if not integer and not math.isfinite(value):
            raise self.error(key, f"must be finite, got {value!r}")
        for bound, test, word in ((gt, lambda v, b: v > b, ">"), (ge, lambda v, b: v >= b, ">="),
                                  (le, lambda v, b: v <= b, "<="), (lt, lambda v, b: v < b, "<")):
            if bound is not None and not test(value, bound):
                raise self.error(key, f"must be {word} {bound}, got {value!r}")
        return int(value) if integer else float(value)

    def numbers(self, key, default=_REQUIRED, *, length=None, **bounds) -> tuple[float, ...]:
        value = self._get(key, default)
        if value is default and key not in self.data:
            return value
        if not isinstance(value, list):
            raise self.error(key, f"must be an array of numbers, got {_type(value)}")
        if length is not None and len(value) != length:
            raise self.error(key, f"must have {length} elements, got {len(value)}")
        if not value:
            raise self.error(key, "must not be empty")
        return tuple(self._check_number(f"{key}[{i}]", v, **bounds) for i, v in enumerate(value))

    def boolean(self, key, default=_REQUIRED) -> bool:
        value = self._get(key, default)
        if not isinstance(value, bool):
            raise self.error(key, f"must be true or false, got {_type(value)} {value!r}")
        return value

    def string(self, key, default=_REQUIRED, *, choices=None) -> str:
        value = self._get(key, default)
        if not isinstance(value, str):
            raise self.error(key, f"must be a string, got {_type(value)} {value!r}")
        if choices is not None and value not in choices:
            raise self.error(key, unknown_choice("value", value, choices))
        return value

    def table(self, key) -> _Table:
        return _Table(self.file, self._name(key), self._get(key, {}))

    def tables(self, key) -> list[_Table]:
        value = self._get(key, _REQUIRED)
        if not isinstance(value, list) or not value:
            raise self.error(key, "must be a non-empty array of tables ([[...]])")
        return [_Table(self.file, f"{self._name(key)}[{i}]", v) for i, v in enumerate(value)]

    def finish(self) -> None:
        unknown = sorted(set(self.data) - self.seen)
        if unknown:
            valid = ", ".join(sorted(self.seen))
            raise self.error(unknown[0], f"unknown field; valid fields here: {valid}")


def _type(value: Any) -> str:
    return {bool: "boolean", int: "integer", float: "float", str: "string", list: "array",
            dict: "table"}.get(type(value), type(value).__name__)


def _theta_values(t: _Table) -> tuple[float, ...]:
    if t.has("theta_deg"):
        values = t.numbers("theta_deg", ge=0.0, le=90.0)
        if list(values) != sorted(set(values)):
            raise t.error("theta_deg", "must be strictly increasing")
        return values
    theta_max = t.number("theta_max_deg", le=90.0, ge=0.0)
    theta_min = t.number("theta_min_deg", 0.0, ge=0.0, le=theta_max)
    step = t.number("dtheta_deg", gt=0.0)
    count = int(math.floor((theta_max - theta_min) / step + 1e-9)) + 1
    return tuple(round(theta_min + i * step, 9) for i in range(count))


def _shell(t: _Table) -> Shell:
    radius = t.number("radius_m", gt=0.0, le=2.0)
    dphi = t.number("dphi_deg", gt=0.0, le=360.0)
    if abs(360.0 / dphi - round(360.0 / dphi)) > 1e-9:
        raise t.error("dphi_deg", f"must divide 360 evenly, got {dphi!r}")
    shell = Shell(radius, dphi, _theta_values(t))
    t.finish()
    return shell


def _refine(t: _Table) -> RefineSpec:
    spec = RefineSpec(int(t.number("budget_points", integer=True, ge=1, le=MAX_POINTS)),
                      t.number("target_db", gt=0.0, le=100.0),
                      int(t.number("levels", RefineSpec.levels, integer=True, ge=1, le=4)))
    t.finish()
    return spec


def _polarizations(t: _Table) -> tuple[str, ...]:
    """``polarizations``: a list of distinct :data:`POLARIZATIONS` that holds the co-polar one
    (every metric and reference is co-polar); stored in the canonical order."""
    value = t._get("polarizations", [CO_POLARIZATION])
    if not isinstance(value, list) or not value:
        raise t.error("polarizations", "must be a non-empty array of strings; valid choices: "
                      + ", ".join(POLARIZATIONS))
    for i, item in enumerate(value):
        if item not in POLARIZATIONS:
            raise t.error(f"polarizations[{i}]", unknown_choice("polarization", item,
                                                                POLARIZATIONS))
        if item in value[:i]:
            raise t.error(f"polarizations[{i}]", f"{item!r} is listed twice")
    if CO_POLARIZATION not in value:
        raise t.error("polarizations", f"must include {CO_POLARIZATION!r}, the co-polar "
                      "reading the metrics and the reference are made of")
    return tuple(p for p in POLARIZATIONS if p in value)


def _grid(t: _Table) -> GridSpec:
    shells = tuple(_shell(s) for s in t.tables("shells"))
    refine = _refine(t.table("refine")) if t.has("refine") else None
    polarizations = _polarizations(t)
    if refine is not None and len(polarizations) > 1:
        # The refinement picks its next point from the co-polar journal; a second polarization
        # of each added point is not part of its rule yet.
        raise t.error("polarizations", "[grid.refine] measures the co-polar (theta) "
                      "polarization only; drop one of them")
    spec = GridSpec(shells, t.string("order", "serpentine", choices=SCAN_ORDERS),
                    t.number("phi_start_deg", 0.0, ge=0.0, lt=360.0), refine, polarizations)
    added = refine.budget_points if refine else 0
    if (spec.point_count + added) * len(polarizations) > MAX_POINTS:
        raise t.error("shells", f"{(spec.point_count + added) * len(polarizations)} "
                      "measurements (grid points with refine.budget_points, times "
                      f"polarizations); at most {MAX_POINTS} per scenario (split the campaign "
                      "into scenarios)")
    t.finish()
    return spec


_DUT_PLACEMENT_KEYS = ("riser", "riser_height_m", "dut_fixture_center_m", "antenna_reference_m")
#: An object's name becomes part of a geom name (``objects/<name>``) and of rerun entity paths.
OBJECT_NAME_RE = re.compile(r"[A-Za-z][A-Za-z0-9_-]{0,39}")
#: The antenna reference sits this far above the top of a DUT body by default (the lab's board).
ANTENNA_ABOVE_TOP_M = 0.0025


def _rig(t: _Table) -> RigSpec:
    d = RigSpec()
    euler = t.numbers("bracket_euler_deg", d.bracket_euler_deg, length=3, ge=-360.0, le=360.0)
    objects = _objects(t) if t.has("objects") else ()
    if t.has("dut"):
        given = next((k for k in _DUT_PLACEMENT_KEYS if t.has(k)), None)
        if given is not None:
            raise t.error(given, "this scenario has a [rig.dut] table: the DUT's position, "
                          "mounting and antenna reference are set there (center_m, mount, "
                          "riser_height_m, antenna_m)")
        t.seen.update(_DUT_PLACEMENT_KEYS)
        dut, riser, riser_height_m, centre, antenna = _dut(t.table("dut"), objects)
    else:
        dut = d.dut
        riser = t.boolean("riser", d.riser)
        riser_height_m = t.number("riser_height_m", d.riser_height_m, gt=0.0, le=0.5)
        centre = _within_reach(t, "dut_fixture_center_m", d.dut_fixture_center_m)
        antenna = _within_reach(t, "antenna_reference_m", d.antenna_reference_m)
    spec = RigSpec(
        riser=riser,
        riser_height_m=riser_height_m,
        dut_fixture_center_m=centre,
        antenna_reference_m=antenna,
        bracket_euler_deg=euler,
        bracket_translation_m=t.numbers("bracket_translation_m", d.bracket_translation_m,
                                        length=3, ge=-0.2, le=0.2),
        absorbers=t.boolean("absorbers", d.absorbers),
        corner_reflector=t.boolean("corner_reflector", d.corner_reflector),
        dut=dut,
        objects=objects,
    )
    t.finish()
    return spec


def _mesh_ref(t: _Table, what: str) -> MeshRef:
    """``mesh`` (a path relative to the scenario file) and ``mesh_scale``, read and checked now:
    a missing, unreadable or flat mesh is an input error before anything is built."""
    from raptar_twin.scenario.meshes import MIN_THICKNESS_M, read_mesh

    name = t.string("mesh")
    scale = t.number("mesh_scale", 1.0, gt=0.0, le=10.0)
    path = Path(name) if Path(name).is_absolute() else Path(t.file).parent / name
    try:
        data = path.read_bytes()
        mesh = read_mesh(path, scale)
    except FileNotFoundError:
        raise t.error("mesh", f"{what}: no such mesh file {str(path)!r}") from None
    except IsADirectoryError:
        raise t.error("mesh", f"{what}: {str(path)!r} is a directory, not a mesh file") from None
    except OSError as exc:
        raise t.error("mesh", f"{what}: cannot read {str(path)!r}: "
                      f"{exc.strerror or exc}") from None
    except ValueError as exc:
        raise t.error("mesh", f"{what}: {str(path)!r} is not a usable mesh: {exc}") from None
    thickness = mesh.thickness_m()
    if thickness < MIN_THICKNESS_M:
        raise t.error("mesh", f"{what}: {str(path)!r} has no volume (its vertices lie in one "
                      f"plane, {thickness * 1000:.3f} mm thick after mesh_scale {scale:g}); "
                      "give the part its thickness")
    return MeshRef(str(path.resolve()), scale, hashlib.sha256(data).hexdigest(), name)


def _objects(t: _Table) -> tuple[RigObject, ...]:
    out: list[RigObject] = []
    for o in t.tables("objects"):
        name = o.string("name")
        if not OBJECT_NAME_RE.fullmatch(name):
            raise o.error("name", f"{name!r} is not a usable object name: 1-40 letters, digits, "
                          "'_' or '-', starting with a letter")
        if any(prev.name == name for prev in out):
            raise o.error("name", f"a second object named {name!r}; object names are unique")
        what = f"object {name!r}"
        shape = o.string("shape", choices=OBJECT_SHAPES)
        size, radius, length, mesh = (0.0, 0.0, 0.0), 0.0, 0.0, None
        if shape == "box":
            size = o.numbers("size_m", length=3, gt=0.0, le=CELL_EXTENT_M)
        elif shape in ("cylinder", "sphere"):
            radius = o.number("radius_m", gt=0.0, le=CELL_EXTENT_M / 2)
            if shape == "cylinder":
                length = o.number("length_m", gt=0.0, le=CELL_EXTENT_M)
        else:
            mesh = _mesh_ref(o, what)
        role = o.string("rf_role", "none", choices=RF_ROLES)
        if role == "none":
            if o.has("reflection_coefficient"):
                raise o.error("reflection_coefficient", f"{what} has rf_role \"none\"; a "
                              "reflection coefficient needs rf_role \"reflector\" or \"absorber\"")
            gamma = 0.0
        else:
            gamma = o.number("reflection_coefficient",
                             ABSORBER_REFLECTION_COEFFICIENT if role == "absorber" else _REQUIRED,
                             ge=-1.0, le=1.0)
        out.append(RigObject(
            name=name, shape=shape, size_m=size, radius_m=radius, length_m=length, mesh=mesh,
            position_m=o.numbers("position_m", length=3, ge=-CELL_EXTENT_M, le=CELL_EXTENT_M),
            rpy_deg=o.numbers("rpy_deg", (0.0, 0.0, 0.0), length=3, ge=-360.0, le=360.0),
            frame=o.string("frame", "base", choices=OBJECT_FRAMES),
            as_built_only=o.boolean("as_built_only", False),
            rf_role=role, reflection_coefficient=gamma))
        o.finish()
    return tuple(out)


def _dut(t: _Table, objects: tuple[RigObject, ...]):
    """(DutSpec, riser, riser_height_m, fixture centre, antenna reference) from ``[rig.dut]``."""
    shape = t.string("shape", "box", choices=DUT_SHAPES)
    size, mesh = DUT_SIZE_M, None
    if shape == "box":
        size = t.numbers("size_m", DUT_SIZE_M, length=3, gt=0.0, le=1.0)
        top_m = size[2] / 2.0
    else:
        mesh = _mesh_ref(t, "the DUT")
        top_m = float(mesh.load().bounds_m[1][2])
    mount = t.string("mount", "table", choices=DUT_MOUNTS)
    riser_height_m, mount_object = RigSpec().riser_height_m, ""
    if mount == "riser":
        riser_height_m = t.number("riser_height_m", riser_height_m, gt=0.0, le=0.5)
    elif mount == "object":
        mount_object = t.string("object", choices=tuple(o.name for o in objects) or ("(none)",))
    centre = _within_reach(t, "center_m", DUT_FIXTURE_CENTER_M)
    antenna_local = t.numbers("antenna_m", (0.0, 0.0, top_m + ANTENNA_ABOVE_TOP_M), length=3,
                              ge=-0.5, le=0.5)
    antenna = tuple(c + a for c, a in zip(centre, antenna_local))
    lift = riser_height_m if mount == "riser" else 0.0
    distance = math.dist((antenna[0], antenna[1], antenna[2] + lift), SHOULDER_M)
    if distance > PANDA_REACH_M + TOOL_REACH_M:
        raise t.error("antenna_m" if t.has("antenna_m") else "center_m",
                      f"the DUT's antenna reference is {distance:.2f} m from the robot's "
                      f"shoulder; the probe reaches at most {PANDA_REACH_M + TOOL_REACH_M:.2f} m")
    t.finish()
    return DutSpec(shape, size, mesh, mount, mount_object), mount == "riser", riser_height_m, \
        centre, antenna


def dut_body_points_m(rig: RigSpec) -> list[tuple[float, float, float]]:
    """The DUT body's box corners or mesh vertices relative to the antenna reference point."""
    centre, antenna = rig.dut_fixture_center_m, rig.antenna_reference_m
    if rig.dut.shape == "mesh":
        points = rig.dut.mesh.load().vertices_m
    else:
        hx, hy, hz = (s / 2.0 for s in rig.dut.size_m)
        points = [(x, y, z) for x in (-hx, hx) for y in (-hy, hy) for z in (-hz, hz)]
    offset = [c - a for c, a in zip(centre, antenna)]
    return [(float(px) + offset[0], float(py) + offset[1], float(pz) + offset[2])
            for px, py, pz in points]


def dut_clearance_radius_m(rig: RigSpec) -> float:
    """The smallest scan radius that keeps the probe aperture outside the DUT body: the farthest
    point of the body above the antenna reference's horizontal plane (0 when, as in the lab, the
    whole body lies below it)."""
    reach = [math.dist((0.0, 0.0, 0.0), p) for p in dut_body_points_m(rig) if p[2] > 0.0]
    return max(reach, default=0.0)


def _within_reach(t: _Table, key: str, default: tuple[float, float, float]) -> tuple[float, ...]:
    """A point of the cell (robot base frame) the probe can get near: within the Panda's reach
    from its shoulder plus the bracket and horn, and above the floor."""
    point = t.numbers(key, default, length=3, ge=-CELL_EXTENT_M, le=CELL_EXTENT_M)
    distance = math.dist(point, SHOULDER_M)
    if distance > PANDA_REACH_M + TOOL_REACH_M:
        raise t.error(key, f"{list(point)} is {distance:.2f} m from the robot's shoulder; the "
                      f"probe reaches at most {PANDA_REACH_M + TOOL_REACH_M:.2f} m")
    return point


def _placement(t: _Table) -> PlacementSpec:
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


def _robot(t: _Table) -> RobotSpec:
    d = RobotSpec()
    spec = RobotSpec(
        profile=t.string("profile", d.profile, choices=tuple(ROBOT_PROFILES)),
        scaling=t.number("scaling", d.scaling, gt=0.0, le=1.0),
        home_q_rad=t.numbers("home_q_rad", d.home_q_rad, length=7),
        repeatability_m=t.number("repeatability_m", d.repeatability_m, ge=0.0, le=0.01),
        safety_clearance_m=t.number("safety_clearance_m", d.safety_clearance_m, ge=0.0, le=0.1),
    )
    t.finish()
    return spec


def _ik(t: _Table) -> IKSpec:
    d = IKSpec()
    spec = IKSpec(
        selection=t.string("selection", d.selection, choices=IK_SELECTIONS),
        min_clearance_m=t.number("min_clearance_m", d.min_clearance_m, ge=0.0, le=0.1),
        sigma_min=t.number("sigma_min", d.sigma_min, ge=0.0, le=1.0),
        q7_samples=t.number("q7_samples", d.q7_samples, integer=True, ge=1, le=720),
    )
    t.finish()
    return spec


def _planning(t: _Table) -> PlanningSpec:
    d = PlanningSpec()
    spec = PlanningSpec(
        planner=t.string("planner", d.planner, choices=PLANNER_NAMES),
        timeout_s=t.number("timeout_s", d.timeout_s, gt=0.0, le=600.0),
    )
    t.finish()
    return spec


def _acquisition(t: _Table) -> AcquisitionSpec:
    d = AcquisitionSpec()
    dwell = t.string("dwell", d.dwell, choices=DWELL_MODES)
    if dwell == "fixed":
        stray = next((k for k in ADAPTIVE_DWELL_FIELDS if t.has(k)), None)
        if stray is not None:
            raise t.error(stray, 'only read with dwell = "adaptive"; with a fixed dwell set '
                          'dwell_s')
    elif t.has("dwell_s"):
        raise t.error("dwell_s", 'not read with dwell = "adaptive"; dwell_min_s and dwell_max_s '
                      'bound the dwell')
    spec = AcquisitionSpec(
        dwell_s=t.number("dwell_s", d.dwell_s, gt=0.0, le=3600.0),
        dwell=dwell,
        dwell_min_s=t.number("dwell_min_s", d.dwell_min_s, gt=0.0, le=3600.0),
        dwell_max_s=t.number("dwell_max_s", d.dwell_max_s, gt=0.0, le=3600.0),
        dwell_tolerance_db=t.number("dwell_tolerance_db", d.dwell_tolerance_db, gt=0.0, le=10.0),
        dwell_stable_reads=t.number("dwell_stable_reads", d.dwell_stable_reads, integer=True,
                                    ge=1, le=1000),
        dwell_poll_s=t.number("dwell_poll_s", d.dwell_poll_s, ge=0.01, le=60.0),
        center_freq_hz=t.number("center_freq_hz", d.center_freq_hz, ge=MIXED_RANGE_HZ[0],
                                 le=MIXED_RANGE_HZ[1]),
        span_hz=t.number("span_hz", d.span_hz, ge=SPAN_RANGE_HZ[0], le=SPAN_RANGE_HZ[1]),
        rbw_hz=t.number("rbw_hz", d.rbw_hz, ge=RBW_RANGE_HZ[0], le=RBW_RANGE_HZ[1]),
        vbw_hz=t.number("vbw_hz", d.vbw_hz, ge=VBW_RANGE_HZ[0], le=VBW_RANGE_HZ[1]),
        sweep_points=t.number("sweep_points", d.sweep_points, integer=True,
                              ge=SWEEP_POINTS_RANGE[0], le=SWEEP_POINTS_RANGE[1]),
        reference_level_dbm=t.number("reference_level_dbm", d.reference_level_dbm,
                                     ge=REFERENCE_LEVEL_RANGE_DBM[0],
                                     le=REFERENCE_LEVEL_RANGE_DBM[1]),
        power_min_dbm=t.number("power_min_dbm", d.power_min_dbm),
        power_max_dbm=t.number("power_max_dbm", d.power_max_dbm),
        min_snr_db=t.number("min_snr_db", d.min_snr_db, ge=0.0, le=60.0),
        timeout_s=t.number("timeout_s", d.timeout_s, gt=0.0, le=600.0),
        power_from=t.string("power_from", d.power_from, choices=POWER_SOURCES),
    )
    if spec.power_min_dbm >= spec.power_max_dbm:
        raise t.error("power_min_dbm", "must be below acquisition.power_max_dbm")
    if spec.dwell_max_s < spec.dwell_min_s:
        raise t.error("dwell_max_s", f"must not be below acquisition.dwell_min_s "
                      f"({spec.dwell_min_s:g})")
    t.finish()
    return spec


def _rf(t: _Table, probe: ProbeSpec | None = None) -> RfConfig:
    """The typed RF model configuration; names, types and ranges are validated by rf.config.
    A declared ``[probe]`` sets the horn aperture the RF model uses (and ``[rf]`` may not)."""
    if probe is None:
        return rf_config_from_mapping(t.data, t.file, t.path) if t.data else RfConfig()
    for key in ("horn_aperture_e_m", "horn_aperture_h_m"):
        if key in t.data:
            raise t.error(key, "this scenario has a [probe] table: the horn aperture is set "
                          "there (aperture_e_m, aperture_h_m)")
    flare_e_m, flare_h_m = flare_slant_lengths_m(probe)
    values = {"horn_aperture_e_m": probe.aperture_e_m, "horn_aperture_h_m": probe.aperture_h_m,
              "horn_flare_e_m": flare_e_m, "horn_flare_h_m": flare_h_m, **t.data}
    return rf_config_from_mapping(values, t.file, t.path)


def flare_slant_lengths_m(probe: ProbeSpec) -> tuple[float, float]:
    """(E-plane, H-plane) slant lengths from the aperture edge to the flare's virtual apex of a
    pyramidal horn flaring from the square throat to the aperture over ``length_m``: they set
    the horn's quadratic aperture phase error in the near-field model."""
    def slant(aperture_m: float) -> float:
        if aperture_m <= probe.throat_m:  # no flare in this plane: no phase error (0)
            return 0.0
        apex_m = probe.length_m * aperture_m / (aperture_m - probe.throat_m)
        return math.hypot(apex_m, aperture_m / 2.0)

    return slant(probe.aperture_e_m), slant(probe.aperture_h_m)


def _probe(t: _Table) -> ProbeSpec:
    band = t.string("band", ProbeSpec().band, choices=tuple(PROBE_PRESETS))
    p = PROBE_PRESETS[band]
    spec = ProbeSpec(
        band=band,
        band_hz=p.band_hz,
        mixer_band=t.string("mixer_band", p.mixer_band, choices=tuple(MIXER_BANDS_HZ)),
        aperture_e_m=t.number("aperture_e_m", p.aperture_e_m, gt=0.0, le=0.3),
        aperture_h_m=t.number("aperture_h_m", p.aperture_h_m, gt=0.0, le=0.3),
        length_m=t.number("length_m", p.length_m, gt=0.0, le=0.3),
        throat_m=t.number("throat_m", p.throat_m, gt=0.0, le=0.1),
        mixer_size_m=t.numbers("mixer_size_m", p.mixer_size_m, length=3, gt=0.0, le=0.3),
        mixer_position_m=t.numbers("mixer_position_m", p.mixer_position_m, length=3,
                                   ge=-0.3, le=0.3),
        bracket_plate_size_m=t.numbers("bracket_plate_size_m", p.bracket_plate_size_m,
                                       length=3, gt=0.0, le=0.3),
        bracket_plate_position_m=t.numbers("bracket_plate_position_m",
                                           p.bracket_plate_position_m, length=3, ge=-0.3, le=0.3),
        bracket_arm_size_m=t.numbers("bracket_arm_size_m", p.bracket_arm_size_m, length=3,
                                     gt=0.0, le=0.3),
        bracket_arm_position_m=t.numbers("bracket_arm_position_m", p.bracket_arm_position_m,
                                         length=3, ge=-0.3, le=0.3),
    )
    if spec.throat_m > min(spec.aperture_e_m, spec.aperture_h_m):
        raise t.error("throat_m", f"{spec.throat_m} m is wider than the aperture "
                      f"({spec.aperture_e_m} x {spec.aperture_h_m} m); a horn flares out")
    t.finish()
    return spec


def _check_band(source: str, probe: ProbeSpec, acquisition: AcquisitionSpec,
                rf: RfConfig) -> None:
    """The DUT's tone and the analyzer's centre lie in the probe's waveguide band and its mixer's
    band; else one line naming the field, the bands and the presets that would cover it."""
    mixer_hz = MIXER_BANDS_HZ[probe.mixer_band]
    for field_name, freq in (("acquisition.center_freq_hz", acquisition.center_freq_hz),
                             ("rf.freq_hz", rf.freq_hz)):
        for what, (lo, hi) in ((f"the {probe.band} probe's waveguide band", probe.band_hz),
                               (f"the {probe.mixer_band}-band mixer's band", mixer_hz)):
            if not lo <= freq <= hi:
                fits = [n for n, pr in PROBE_PRESETS.items()
                        if pr.band_hz[0] <= freq <= pr.band_hz[1]]
                hint = (f"set [probe] band = one of {', '.join(fits)}" if fits
                        else "no shipped probe preset covers it")
                raise ScenarioError(source, field_name,
                                    f"{freq / 1e9:g} GHz is outside {what} {lo / 1e9:g}-"
                                    f"{hi / 1e9:g} GHz; {hint}")


def _expect(t: _Table) -> ExpectSpec:
    bands = []
    for metric in BAND_METRICS:
        band = t.numbers(metric, None, length=2)
        if band is None:
            continue
        low, high = band
        if low > high:
            raise t.error(metric, f"band [{low}, {high}] has low above high")
        bands.append((metric, float(low), float(high)))
    spec = ExpectSpec(
        coverage_min=t.number("coverage_min", None, ge=0.0, le=1.0),
        repeat_mae_db_max=t.number("repeat_mae_db_max", None, gt=0.0),
        bands=tuple(bands),
        baseline=_baseline_tolerances(t.table("baseline")),
    )
    t.finish()
    return spec


def _baseline_tolerances(t: _Table) -> BaselineTolerances:
    d = BaselineTolerances()
    spec = BaselineTolerances(
        power_diff_db_max=t.number("power_diff_db_max", d.power_diff_db_max, ge=0.0, le=60.0),
        mae_drift_db_max=t.number("mae_drift_db_max", d.mae_drift_db_max, ge=0.0, le=60.0),
        pearson_drift_max=t.number("pearson_drift_max", d.pearson_drift_max, ge=0.0, le=2.0),
        coverage_drop_max=t.number("coverage_drop_max", d.coverage_drop_max, ge=0.0, le=1.0),
    )
    t.finish()
    return spec


def _point_indices(t: _Table, key: str, points: int) -> tuple[int, ...]:
    value = t._get(key, [])
    if not isinstance(value, list):
        raise t.error(key, f"must be an array of point indices, got {_type(value)}")
    indices = tuple(t._check_number(f"{key}[{i}]", v, integer=True, ge=0, lt=points)
                    for i, v in enumerate(value))
    if len(set(indices)) != len(indices):
        raise t.error(key, "lists a point index twice")
    return indices


def _faults(t: _Table, points: int) -> FaultSpec:
    d = FaultSpec()
    spec = FaultSpec(
        reflex_at=_point_indices(t, "reflex_at", points),
        reflex_probability=t.number("reflex_probability", d.reflex_probability, ge=0.0, le=0.5),
        reflex_recovery_s=t.number("reflex_recovery_s", d.reflex_recovery_s, ge=0.0, le=600.0),
        lost_link_at=_point_indices(t, "lost_link_at", points),
        analyzer_stall_at=_point_indices(t, "analyzer_stall_at", points),
        analyzer_stall_s=t.number("analyzer_stall_s", d.analyzer_stall_s, gt=0.0, le=60.0),
        garbled_trace_at=_point_indices(t, "garbled_trace_at", points),
        dut_off_at=_point_indices(t, "dut_off_at", points),
        dut_off_s=t.number("dut_off_s", d.dut_off_s, gt=0.0, le=3600.0),
    )
    t.finish()
    return spec


def _recovery(t: _Table) -> RecoverySpec:
    d = RecoverySpec()
    spec = RecoverySpec(
        point_attempts=t.number("point_attempts", d.point_attempts, integer=True, ge=1, le=10),
        reacquire_invalid=t.number("reacquire_invalid", d.reacquire_invalid, integer=True,
                                   ge=0, le=10),
        reacquire_wait_s=t.number("reacquire_wait_s", d.reacquire_wait_s, ge=0.0, le=3600.0),
    )
    t.finish()
    return spec


def _sampling(t: _Table) -> SamplingSpec:
    d = SamplingSpec()
    spec = SamplingSpec(
        min_sphere_radius_m=t.number("min_sphere_radius_m", d.min_sphere_radius_m, gt=0.0, le=1.0),
        amplitude_error_db=t.number("amplitude_error_db", d.amplitude_error_db, gt=0.0, le=10.0),
    )
    t.finish()
    return spec


def _analysis(t: _Table) -> AnalysisSpec:
    spec = AnalysisSpec(convergence_threshold_db=t.number(
        "convergence_threshold_db", AnalysisSpec().convergence_threshold_db, gt=0.0, le=60.0))
    t.finish()
    return spec


def parse_scenario(text: str, source: str = "<memory>") -> Scenario:
    """Parse and validate scenario TOML text; ``source`` names the file in errors."""
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ScenarioError(source, "<toml>", f"not valid TOML: {exc}") from None
    root = _Table(source, "", data)
    name = root.string("name")
    if not SCENARIO_NAME_RE.fullmatch(name):
        raise root.error("name", f"{name!r} is not a usable name (it names the run directory): "
                         "1-80 characters of letters, digits, '.', '_' or '-', starting with a "
                         "letter or digit")
    robot = _robot(root.table("robot"))
    ik = _ik(root.table("ik"))
    if robot.safety_clearance_m > ik.min_clearance_m:
        raise ScenarioError(source, "robot.safety_clearance_m",
                            f"must not exceed ik.min_clearance_m ({ik.min_clearance_m}): the "
                            "shadow would stop motions the planner considers clear")
    rf_table = data.get("rf", {})
    grid = _grid(root.table("grid"))
    rig = _rig(root.table("rig"))
    _check_clear_of_dut(source, grid, rig)
    probe = _probe(root.table("probe")) if "probe" in data else None
    acquisition = _acquisition(root.table("acquisition"))
    rf = _rf(root.table("rf"), probe)
    probe = probe or ProbeSpec()
    _check_band(source, probe, acquisition, rf)
    scenario = Scenario(
        name=name,
        description=root.string("description", ""),
        grid=grid,
        rig=replace(rig, probe=probe),
        placement=_placement(root.table("placement")),
        robot=robot,
        ik=ik,
        planning=_planning(root.table("planning")),
        acquisition=acquisition,
        rf_overrides=tuple(rf_table.items()) if isinstance(rf_table, dict) else (),
        rf=rf,
        expect=_expect(root.table("expect")),
        faults=_faults(root.table("faults"), grid.point_count),
        recovery=_recovery(root.table("recovery")),
        sampling=_sampling(root.table("sampling")),
        analysis=_analysis(root.table("analysis")),
        source=source,
        text=text,
    )
    root.finish()
    return scenario


def _check_clear_of_dut(source: str, grid: GridSpec, rig: RigSpec) -> None:
    floor_m = dut_clearance_radius_m(rig)
    for i, shell in enumerate(grid.shells):
        if shell.radius_m <= floor_m:
            raise ScenarioError(source, f"grid.shells[{i}].radius_m",
                                f"{shell.radius_m} m would put the probe inside the DUT body: "
                                f"the scan radius must exceed {floor_m:.3f} m (the body's "
                                "farthest point above the antenna reference)")


def shipped_scenario_names() -> tuple[str, ...]:
    """Names of the scenarios installed with the package (``raptar_twin.scenarios``)."""
    return tuple(sorted(p.name[:-5] for p in resources.files("raptar_twin.scenarios").iterdir()
                        if p.name.endswith(".toml")))


def resolve_scenario_path(name_or_path: str | Path) -> Path:
    """A path as given when it exists; else a shipped scenario by name (``table4_8cm_20deg``, with
    or without ``.toml``). Neither: ScenarioError listing the shipped names."""
    p = Path(name_or_path)
    if p.exists() or p.parent != Path("."):
        return p
    name = p.name[:-5] if p.name.endswith(".toml") else p.name
    shipped = resources.files("raptar_twin.scenarios") / f"{name}.toml"
    if shipped.is_file():
        return Path(str(shipped))
    raise ScenarioError(str(p), "<file>", "no such file or shipped scenario; shipped scenarios: "
                        + ", ".join(shipped_scenario_names()))


def load_scenario(name_or_path: str | Path) -> Scenario:
    """Read and validate a scenario file, or a shipped scenario by name."""
    p = resolve_scenario_path(name_or_path)
    try:
        with open(p, "rb") as fh:
            data = fh.read(MAX_SCENARIO_BYTES + 1)
    except FileNotFoundError:
        raise ScenarioError(str(p), "<file>", "no such file") from None
    except OSError as exc:
        raise ScenarioError(str(p), "<file>", f"cannot read: {exc.strerror or exc}") from None
    if len(data) > MAX_SCENARIO_BYTES:
        raise ScenarioError(str(p), "<file>", f"larger than {MAX_SCENARIO_BYTES} bytes; not a "
                            "scenario file")
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise ScenarioError(str(p), "<file>", f"not UTF-8 text: {exc.reason} at byte "
                            f"{exc.start}") from None
    return parse_scenario(text, str(p))
