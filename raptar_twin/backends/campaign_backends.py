"""The one place the backends of a campaign are built.

A :class:`Bench` is what a scan drives: a robot, an analyzer and a clock, plus what observes
them (the true probe position, the physics state of a twin, per-point seeding) and how to tear
them down. :func:`build_bench` makes one from backend addresses:

``robot="twin"`` (the as-built MuJoCo world under physics) or ``"franka://HOST"`` (the real arm
through franky, with the live safety shadow); ``analyzer="twin"`` (the virtual PXA over TCP, fed by
the RF model at the true probe pose) or any VISA resource string (a real instrument through the
same driver). Only the all-twin bench runs on a simulated clock; any hardware means the wall
clock. With a real arm and the virtual analyzer, the analyzer follows the arm's *measured*
joints through the twin's kinematics (motion rehearsal).

A notebook builds a bench exactly as the CLI does, or assembles one from its own objects.
"""

from __future__ import annotations

import re
import threading
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np

from raptar_twin.backends.addresses import FRANKA_SCHEME, TWIN
from raptar_twin.backends.clock import SimClock, WallClock
from raptar_twin.backends.faults import FaultInjector
from raptar_twin.backends.netcheck import CONNECT_TIMEOUT_S, tcp_connect_problem
from raptar_twin.backends.protocols import (
    Clock,
    PhysicsStateSource,
    ProbePoseSource,
    RobotBackend,
    ScanObserver,
    ScanObserverBase,
    SeededDraws,
    SpectrumAnalyzer,
)
from raptar_twin.errors import InstrumentError, RaptarError, ScenarioError
from raptar_twin.records import CO_POLARIZATION, POLARIZATIONS
from raptar_twin.scenario.grid import ScanPoint
from raptar_twin.scenario.spec import Scenario

if TYPE_CHECKING:
    from raptar_twin.backends.franka import FrankaRobot
    from raptar_twin.cell.scene import Scene



@dataclass
class Bench:
    """The backends of one campaign. Use as a context manager (or call :meth:`close`).

    ``pose_source`` gives the probe's true pose (physics on the twin, measured joints through the
    nominal kinematics on a real arm); ``physics`` is set when the robot is simulated (the rerun
    recorder streams its state); ``observers`` are scan observers the backends need (per-point
    seeding of the twin's random draws, the scenario's injected ``faults``). ``description`` and
    ``rig`` go into ``meta.json``.
    """

    robot: RobotBackend
    analyzer: SpectrumAnalyzer
    clock: Clock
    pose_source: ProbePoseSource | None = None
    physics: PhysicsStateSource | None = None
    observers: tuple[ScanObserver, ...] = ()
    faults: FaultInjector | None = None
    description: dict[str, Any] = field(default_factory=dict)
    rig: dict[str, Any] = field(default_factory=dict)
    closers: list[Callable[[], None]] = field(default_factory=list)

    def probe_position_m(self) -> np.ndarray | None:
        """True aperture position (world frame, m), or None when no pose source is known."""
        if self.pose_source is None:
            return None
        return self.pose_source.true_poses()[0][:3, 3]

    def close(self) -> None:
        while self.closers:
            self.closers.pop()()

    def __enter__(self) -> Bench:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


class TwinSeeding(ScanObserverBase):
    """Seeds every simulated random draw of a point from (seed, device, point index), so a resumed
    run draws exactly what the uninterrupted run would have drawn."""

    def __init__(self, seed: int, robot: SeededDraws | None = None,
                 emulator: SeededDraws | None = None) -> None:
        self.seed, self.robot, self.emulator = seed, robot, emulator

    def on_point_start(self, point: ScanPoint) -> None:
        # A cross-polar reading draws its own stream (the co-polar one keeps the seeds it has
        # always had, so single-polarization runs draw what they did).
        pol = () if point.polarization == CO_POLARIZATION \
            else (POLARIZATIONS.index(point.polarization),)
        if self.robot is not None:
            self.robot.rng = np.random.default_rng([self.seed, 1, point.index, *pol])
        if self.emulator is not None:
            self.emulator.rng = np.random.default_rng([self.seed, 2, point.index, *pol])


def build_bench(scenario: Scenario, *, robot: str = TWIN, analyzer: str = TWIN, seed: int = 0,
                day: int = 0, q_init_rad: Sequence[float] | None = None,
                lab_start_s: float = 0.0) -> Bench:
    """Backends for ``scenario`` from their addresses (see the module docstring).

    ``seed`` seeds the twin's noise, ``day`` its as-built calibration draw; ``q_init_rad`` and
    ``lab_start_s`` put a resumed twin where the last measurement left it.
    """
    hardware_robot = robot != TWIN
    if hardware_robot and not robot.startswith(FRANKA_SCHEME):
        raise ScenarioError("<backends>", "robot", f"unknown robot backend {robot!r}; valid "
                            f"choices: {TWIN}, {FRANKA_SCHEME}HOST")
    _check_faults_injectable(scenario, hardware_robot, analyzer != TWIN)
    from raptar_twin.cell.collision import check_cell_geometry

    check_cell_geometry(scenario)
    clock: Clock = SimClock(lab_start_s) if (analyzer == TWIN and not hardware_robot) \
        else WallClock()
    bench = Bench(robot=None, analyzer=None, clock=clock)  # type: ignore[arg-type]
    try:
        if hardware_robot:
            _add_franka(bench, scenario, robot)
        else:
            _add_twin_robot(bench, scenario, seed, day, q_init_rad)
        emulator, server = _add_analyzer(bench, scenario, analyzer, seed)
        twin_robot = None if hardware_robot else bench.robot
        bench.observers = (TwinSeeding(seed, twin_robot, emulator),)
        if scenario.faults.any:
            bench.faults = FaultInjector(scenario.faults, seed, robot=twin_robot,
                                         emulator=emulator, server=server)
            bench.observers += (bench.faults,)
    except BaseException:
        bench.close()
        raise
    return bench


def _check_faults_injectable(scenario: Scenario, hardware_robot: bool,
                             hardware_analyzer: bool) -> None:
    """Injected faults rehearse the lab on the twin; real hardware has faults of its own."""
    faults = scenario.faults
    for hardware, has, what in ((hardware_robot, faults.robot_faults, "robot"),
                                (hardware_analyzer, faults.analyzer_faults, "analyzer")):
        if hardware and has:
            raise ScenarioError(scenario.source, "faults",
                                f"injected {what} faults need the twin {what} (--{what} twin); "
                                f"remove them from [faults] to use the real {what}")


def _add_franka(bench: Bench, scenario: Scenario, url: str) -> None:
    from raptar_twin.backends.measured_pose import MeasuredPoseSource
    from raptar_twin.cell.scene import nominal_scene

    scene = nominal_scene(scenario.rig)
    bench.robot = connect_franka(url, scenario, clock=bench.clock, scene=scene)
    bench.closers.append(bench.robot.close)
    bench.pose_source = MeasuredPoseSource(bench.robot, scene)
    rig = scenario.rig
    bench.rig = {"nominal": {"bracket_euler_deg": list(rig.bracket_euler_deg),
                             "bracket_translation_m": list(rig.bracket_translation_m),
                             "sphere_centre_m": list(rig.sphere_centre_m)},
                 "as_built": "the lab rig (measured, not simulated)"}
    bench.description["robot"] = f"Franka via franky at {url} (live safety shadow)"


def _add_twin_robot(bench: Bench, scenario: Scenario, seed: int, day: int,
                    q_init_rad: Sequence[float] | None) -> None:
    from raptar_twin.backends.twin import TwinRobot, TwinWorld

    world = TwinWorld(scenario, day_seed=day)
    twin = TwinRobot(world, bench.clock, np.random.default_rng([seed, 1]), q_init_rad=q_init_rad)
    bench.robot = bench.pose_source = bench.physics = twin
    bench.rig = world.describe()
    bench.description["robot"] = "twin (MuJoCo physics, as-built rig)"


def _add_analyzer(bench: Bench, scenario: Scenario, analyzer: str, seed: int):
    """The PXA driver on ``analyzer``; for ``twin``, a virtual PXA served over TCP first.
    Returns the virtual PXA and its server (or None, None)."""
    from raptar_twin.backends.pxa.driver import PxaAnalyzer

    emulator = server = None
    resource = analyzer
    if analyzer == TWIN:
        from raptar_twin.backends.pxa.emulator import VirtualPXA
        from raptar_twin.backends.pxa.server import serve_analyzer
        from raptar_twin.rf import build_rf_model
        from raptar_twin.scenario.objects import rf_plates

        rf_model = build_rf_model(scenario.rf, base_dir=scenario.base_dir,
                                  plates=rf_plates(scenario.rig, scenario.rf))
        emulator = VirtualPXA(rf_model, bench.pose_source, bench.clock,
                              np.random.default_rng([seed, 2]), emission=scenario.rig.dut.emission)
        server = serve_analyzer(emulator)
        bench.closers.append(server.close)
        resource = server.resource_string
    bench.analyzer = PxaAnalyzer(resource, timeout_s=scenario.acquisition.timeout_s)
    bench.closers.append(bench.analyzer.close)
    bench.description.update({"analyzer": "virtual PXA over TCP" if emulator else resource,
                              "analyzer_resource": resource,
                              "clock": type(bench.clock).__name__})
    return emulator, server


def connect_franka(url: str, scenario: Scenario, *, clock: Clock | None = None,
                   shadow: bool = True, scene: Scene | None = None,
                   timeout_s: float = CONNECT_TIMEOUT_S) -> FrankaRobot:
    """The real arm at ``franka://HOST``: profile and scaling from the scenario's [robot] table;
    with ``shadow`` the live safety shadow watches it in ``scene`` (default: the nominal scene)
    at ``robot.safety_clearance_m``. ScenarioError for a bad URL, RobotFault when unreachable."""
    from raptar_twin.arm import get_profile
    from raptar_twin.backends.franka import FrankaRobot, parse_franka_url

    address = parse_franka_url(url)
    watcher = None
    if shadow:
        from raptar_twin.cell.safety import SafetyShadow
        from raptar_twin.cell.scene import nominal_scene

        watcher = SafetyShadow(scene if scene is not None else nominal_scene(scenario.rig),
                               scenario.robot.safety_clearance_m)
    return FrankaRobot(address.host, get_profile(scenario.robot.profile), scenario.robot.scaling,
                       clock=clock, shadow=watcher, connect_timeout_s=timeout_s)


# VISA TCP/IP resource forms and their ports (raw socket, VXI-11 portmapper, HiSLIP).
_SOCKET_RE = re.compile(r"^TCPIP\d*::([^:]+)::(\d+)::SOCKET$", re.IGNORECASE)
_HISLIP_RE = re.compile(r"^TCPIP\d*::([^:]+)::hislip\d*(::INSTR)?$", re.IGNORECASE)
_INSTR_RE = re.compile(r"^TCPIP\d*::([^:]+)(::inst\d*)?(::INSTR)?$", re.IGNORECASE)
VXI11_PORT, HISLIP_PORT = 111, 4880


def visa_tcp_endpoint(resource: str) -> tuple[str, int] | None:
    """(host, port) a TCP/IP VISA resource connects to, or None (USB, GPIB, pyvisa-sim, ...)."""
    for rx, port in ((_SOCKET_RE, None), (_HISLIP_RE, HISLIP_PORT), (_INSTR_RE, VXI11_PORT)):
        m = rx.match(resource.strip())
        if m:
            return m.group(1), int(m.group(2)) if port is None else port
    return None


def connect_analyzer(resource: str, timeout_s: float) -> SpectrumAnalyzer:
    """The PXA driver on ``resource``, or InstrumentError within ``timeout_s`` (one line): a TCP
    reachability probe first, then the VISA open in a thread so a hung open cannot block."""
    from raptar_twin.backends.pxa.driver import PxaAnalyzer

    endpoint = visa_tcp_endpoint(resource)
    if endpoint is not None:
        host, port = endpoint
        problem = tcp_connect_problem(host, port, timeout_s)
        if problem is not None:
            timed_out, reason = problem
            if timed_out:
                raise InstrumentError(f"analyzer {resource!r}: no answer from {host}:{port} "
                                      f"within {timeout_s:g} s")
            raise InstrumentError(f"analyzer {resource!r}: cannot connect to {host}:{port}: "
                                  f"{reason}")
    result: dict = {}

    def connect() -> None:
        try:
            result["analyzer"] = PxaAnalyzer(resource, timeout_s=timeout_s)
        except BaseException as exc:  # handed to the caller's thread
            result["error"] = exc

    worker = threading.Thread(target=connect, name="connect-analyzer", daemon=True)
    worker.start()
    worker.join(timeout_s)
    if worker.is_alive():
        raise InstrumentError(f"analyzer {resource!r}: not opened within {timeout_s:g} s")
    if "error" in result:
        error = result["error"]
        if isinstance(error, RaptarError):
            raise error
        raise InstrumentError(f"analyzer {resource!r}: {' '.join(str(error).split())}")
    return result["analyzer"]
