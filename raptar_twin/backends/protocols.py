"""Backend protocols: what the scan controller may call, nothing more.

The controller is typed only against these; :func:`raptar_twin.backends.campaign_backends.build_bench` constructs
the concrete backends (twin or hardware). Runtime-checkable so wiring code can assert what it was
handed. Observers of a scan (progress, recording, the twin's per-point seeding) implement
:class:`ScanObserver`; :class:`ScanObserverBase` gives no-op defaults.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import TYPE_CHECKING, Any, Protocol, runtime_checkable

import numpy as np

from raptar_twin.backends.pxa.scpi import Acquisition, AnalyzerSettings, ConvergedDwell
from raptar_twin.records import PointRecord
from raptar_twin.scenario.grid import ScanPoint

if TYPE_CHECKING:
    from raptar_twin.motion.point_motion import PointMotion
    from raptar_twin.motion.trajectory import TimedTrajectory

__all__ = ["Acquisition", "AnalyzerSettings", "Clock", "ConvergedDwell", "PhysicsStateSource",
           "ProbePoseSource", "RobotBackend", "ScanObserver", "ScanObserverBase", "SeededDraws",
           "SpectrumAnalyzer"]


@runtime_checkable
class Clock(Protocol):
    """Time source for dwell and sweep timing: sim time on the twin, wall time on hardware."""

    def now_s(self) -> float:
        """Seconds on this clock's timeline."""
        ...

    def sleep(self, duration_s: float) -> None:
        """Let ``duration_s`` pass (twin: advance simulated time; hardware: ``time.sleep``)."""
        ...


@runtime_checkable
class SpectrumAnalyzer(Protocol):
    """A swept spectrum analyzer used as a MAX-HOLD power meter at the DUT frequency."""

    def identify(self) -> str:
        """The ``*IDN?`` string."""
        ...

    def configure(self, settings: AnalyzerSettings) -> None:
        """Apply the campaign settings once; raises InstrumentError listing SYST:ERR? entries."""
        ...

    def read_settings(self) -> AnalyzerSettings:
        """The settings as the instrument reports them."""
        ...

    def acquire(self, dwell_s: float, clock: Clock) -> Acquisition:
        """Restart MAX HOLD, trigger, dwell on ``clock``, wait (*OPC?), fetch, extract P_rx."""
        ...

    def acquire_converged(self, dwell: ConvergedDwell, clock: Clock) -> Acquisition:
        """Restart MAX HOLD, trigger, read the held trace until P_rx stops growing (or
        ``dwell.max_s``), stop the sweeps; the acquisition names the dwell used."""
        ...

    def recover(self) -> None:
        """After an InstrumentError: reconnect and re-apply the settings, or raise InstrumentError."""
        ...

    def close(self) -> None:
        ...


@runtime_checkable
class RobotBackend(Protocol):
    """A 7-DoF arm that executes timed joint trajectories (the twin, or the real Franka)."""

    def joint_positions(self) -> np.ndarray:
        """Measured joint positions (rad, 7)."""
        ...

    def joint_velocities(self) -> np.ndarray:
        """Measured joint velocities (rad/s, 7)."""
        ...

    def execute(self, trajectory: TimedTrajectory) -> Any:
        """Run a timed joint trajectory that starts at the current state; returns when the motion
        is done (with a backend-specific execution summary). Raises RobotFault on reflex, contact
        or lost link."""
        ...

    def wait_settled(self) -> float:
        """Block until the arm is still; returns the settling time (s on the run's clock)."""
        ...

    def stop(self) -> None:
        """Stop any motion and hold the current position."""
        ...

    def recover(self) -> None:
        """Clear a fault so the arm can move again (e.g. franky's automatic error recovery)."""
        ...

    def close(self) -> None:
        ...


@runtime_checkable
class ProbePoseSource(Protocol):
    """Where the probe and the DUT truly are: the virtual PXA evaluates the RF model there."""

    def true_poses(self) -> tuple[np.ndarray, np.ndarray]:
        """(T_world_probe, T_world_dut), 4x4 homogeneous, metres."""
        ...


@runtime_checkable
class PhysicsStateSource(Protocol):
    """A simulated backend whose physics state can be watched (the twin robot)."""

    display_model: Any  # mujoco.MjModel the listeners' data belongs to (the cell as drawn)

    def add_state_listener(self, listener: Callable[[float, Any], None]) -> None:
        """Call ``listener(sim_time_s, mjdata)`` during motion and at every settled pose."""
        ...


@runtime_checkable
class SeededDraws(Protocol):
    """A simulated backend whose random draws all come from ``rng`` (None: it draws nothing).

    The campaign replaces the generator at the start of every point with one seeded from (run
    seed, device, point), so a resumed run draws exactly what the uninterrupted run would have
    drawn; the twin robot and the virtual PXA implement it.
    """

    rng: np.random.Generator | None


@runtime_checkable
class ScanObserver(Protocol):
    """Watches a scan (progress, recording, per-point seeding of simulated devices); it never
    steers it. ``on_point_start`` runs before a point is planned, ``on_point`` after its record
    is journaled (``motion`` is None for records replayed on resume)."""

    def on_point_start(self, point: ScanPoint) -> None: ...

    def on_point(self, record: PointRecord, motion: PointMotion | None) -> None: ...


class ScanObserverBase:
    """No-op :class:`ScanObserver`: subclass and override what you watch."""

    def on_point_start(self, point: ScanPoint) -> None:
        pass

    def on_point(self, record: PointRecord, motion: PointMotion | None) -> None:
        pass
