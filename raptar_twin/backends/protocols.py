"""Backend protocols: what the scan controller may call, nothing more.

The controller is typed only against these; ``cli`` constructs the concrete backends (twin or
hardware). Runtime-checkable so wiring code can assert what it was handed.
"""

from __future__ import annotations

from typing import Any, Protocol, runtime_checkable

import numpy as np

from raptar_twin.backends.pxa.scpi import Acquisition, AnalyzerSettings

__all__ = ["Acquisition", "AnalyzerSettings", "Clock", "RobotBackend", "SpectrumAnalyzer"]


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

    def execute(self, trajectory: Any) -> Any:
        """Run a :class:`raptar_twin.motion.trajectory.TimedTrajectory` that starts at the current state;
        returns when the motion is done. Raises RobotFault on reflex, contact or lost link."""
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
