"""The whole scenario: the frozen :class:`Scenario` every stage reads, and ``parse_scenario``
(TOML text -> Scenario), which reads each section with its own module and checks what spans
sections (the probe clear of the DUT, the tone in the probe's bands, the safety clearance).

Every problem is reported as one :class:`~raptar_twin.errors.ScenarioError` naming the file,
the dotted field path (``grid.shells[0].radius_m``) and what is wrong; unknown keys are
rejected too, so a typo never silently falls back to a default.
"""

from __future__ import annotations

import hashlib
import re
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

from raptar_twin.errors import ScenarioError
from raptar_twin.rf.config import RfConfig
from raptar_twin.scenario.acquisition_spec import AcquisitionSpec, read_acquisition
from raptar_twin.scenario.analysis_spec import AnalysisSpec, read_analysis
from raptar_twin.scenario.emission_spec import apply_emission_power, check_emission
from raptar_twin.scenario.expect_spec import ExpectSpec, read_expect
from raptar_twin.scenario.faults_spec import FaultSpec, RecoverySpec, read_faults, read_recovery
from raptar_twin.scenario.grid_spec import GridSpec, read_grid
from raptar_twin.scenario.health_spec import HealthSpec, read_health
from raptar_twin.scenario.motion_spec import (
    IKSpec,
    PlanningSpec,
    RobotSpec,
    read_ik,
    read_planning,
    read_robot,
)
from raptar_twin.scenario.placement_spec import PlacementSpec, read_placement
from raptar_twin.scenario.probe_spec import ProbeSpec, check_band, read_probe
from raptar_twin.scenario.rf_spec import read_rf
from raptar_twin.scenario.rig_spec import MeshRef, RigSpec, check_clear_of_dut, read_rig
from raptar_twin.scenario.sampling_spec import SamplingSpec, read_sampling
from raptar_twin.toml_table import Table, load_toml


def scenario_text_hash(text: str) -> str:
    """SHA-256 (hex) of the exact scenario text (UTF-8, no newline normalization): the identity a
    run directory is bound to."""
    return hashlib.sha256(text.encode("utf-8")).hexdigest()


#: A scenario name becomes a path component (runs/<name>-<UTC>, baselines): no separators,
#: no leading dot, no whitespace or control characters.
SCENARIO_NAME_RE = re.compile(r"[A-Za-z0-9][A-Za-z0-9._-]{0,79}")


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
    health: HealthSpec = HealthSpec()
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


def parse_scenario(text: str, source: str = "<memory>") -> Scenario:
    """Parse and validate scenario TOML text; ``source`` names the file in errors."""
    data = load_toml(text, source, "scenario file")
    root = Table(source, "", data)
    name = root.string("name")
    if not SCENARIO_NAME_RE.fullmatch(name):
        raise root.error("name", f"{name!r} is not a usable name (it names the run directory): "
                         "1-80 characters of letters, digits, '.', '_' or '-', starting with a "
                         "letter or digit")
    robot = read_robot(root.table("robot"))
    ik = read_ik(root.table("ik"))
    if robot.safety_clearance_m > ik.min_clearance_m:
        raise ScenarioError(source, "robot.safety_clearance_m",
                            f"must not exceed ik.min_clearance_m ({ik.min_clearance_m}): the "
                            "shadow would stop motions the planner considers clear")
    rf_table = data.get("rf", {})
    grid = read_grid(root.table("grid"))
    rig = read_rig(root.table("rig"))
    check_clear_of_dut(source, grid, rig)
    probe = read_probe(root.table("probe")) if "probe" in data else None
    acquisition = read_acquisition(root.table("acquisition"))
    rf = read_rf(root.table("rf"), probe)
    probe = probe or ProbeSpec()
    check_band(source, probe, acquisition, rf)
    emission = rig.dut.emission
    check_emission(source, emission, probe, acquisition, rf)
    rf = apply_emission_power(source, emission, rf_table, rf)
    scenario = Scenario(
        name=name,
        description=root.string("description", ""),
        grid=grid,
        rig=replace(rig, probe=probe),
        placement=read_placement(root.table("placement")),
        robot=robot,
        ik=ik,
        planning=read_planning(root.table("planning")),
        acquisition=acquisition,
        rf_overrides=tuple(rf_table.items()) if isinstance(rf_table, dict) else (),
        rf=rf,
        expect=read_expect(root.table("expect")),
        faults=read_faults(root.table("faults"), grid.point_count),
        recovery=read_recovery(root.table("recovery")),
        health=read_health(root.table("health")),
        sampling=read_sampling(root.table("sampling")),
        analysis=read_analysis(root.table("analysis")),
        source=source,
        text=text,
    )
    root.finish()
    return scenario
