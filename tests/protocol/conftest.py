"""Protocol-test helpers: exact SCPI exchange scripts (pymeasure's expected_protocol idea)."""

from __future__ import annotations

import math
from collections.abc import Iterator, Sequence
from contextlib import contextmanager

import numpy as np
import pytest

from raptar_twin.backends.clock import SimClock
from raptar_twin.backends.pxa.driver import SIM_RESOURCE, PxaAnalyzer
from raptar_twin.backends.pxa.emulator import StaticPoseSource, VirtualPXA
from raptar_twin.backends.pxa.server import serve_analyzer
from raptar_twin.rf import RfConfig, build_rf_model

Exchange = tuple[str, "str | None"]  # (command sent, response received; None for a write)
NO_ERROR = (":SYST:ERR?", '+0,"No error"')
DUT_POS_M = np.array([0.44, 0.17, 0.1225])  # DUT antenna reference point, released lab scripts
SIM_TIMEOUT_S = 1.0
TCP_TIMEOUT_S = 2.0


@contextmanager
def expected_protocol(analyzer: PxaAnalyzer, exchanges: Sequence[Exchange]) -> Iterator[list[Exchange]]:
    """Fail unless the block performs exactly ``exchanges``, in order: nothing unused, nothing extra.

    Responses come from the real pyvisa-sim description, so a script line also pins what the
    simulated instrument answers. Checked even when the block raises (then re-raised).
    """
    seen: list[Exchange] = []
    previous = analyzer.observer
    analyzer.observer = lambda command, response: seen.append((command, response))
    try:
        yield seen
    except BaseException:
        analyzer.observer = previous
        _compare(seen, exchanges)
        raise
    analyzer.observer = previous
    _compare(seen, exchanges)


def _compare(seen: Sequence[Exchange], expected: Sequence[Exchange]) -> None:
    expected = list(expected)
    for i, (got, want) in enumerate(zip(seen, expected)):
        assert got == want, f"exchange {i}: driver did {got!r}, script expects {want!r}"
    assert len(seen) <= len(expected), f"unexpected extra exchanges: {list(seen[len(expected):])!r}"
    assert len(seen) >= len(expected), f"scripted exchanges never used: {expected[len(seen):]!r}"


@pytest.fixture
def sim_pxa() -> Iterator[PxaAnalyzer]:
    pxa = PxaAnalyzer(SIM_RESOURCE, timeout_s=SIM_TIMEOUT_S)
    yield pxa
    pxa.close()


def probe_on_boresight(radius_m: float, roll_rad: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
    """By hand: DUT frame = world axes at the DUT point; probe r above it looking down.

    Probe rotation = Rx(pi) (+z_probe = -z_world toward the DUT, +x_probe = +x_world, co-polar
    with the DUT) followed by a roll about the probe z axis.
    """
    T_dut = np.eye(4)
    T_dut[:3, 3] = DUT_POS_M
    c, s = math.cos(roll_rad), math.sin(roll_rad)
    roll = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    T_probe = np.eye(4)
    T_probe[:3, :3] = np.diag([1.0, -1.0, -1.0]) @ roll
    T_probe[:3, 3] = DUT_POS_M + np.array([0.0, 0.0, radius_m])
    return T_probe, T_dut


class Bench:
    """A virtual PXA on 127.0.0.1 (ephemeral port) and the real driver talking to it."""

    def __init__(self, noise: bool, seed: int = 1234, radius_m: float = 0.05) -> None:
        self.model = build_rf_model(RfConfig())
        self.poses = StaticPoseSource(*probe_on_boresight(radius_m))
        self.clock = SimClock()
        self.emulator = VirtualPXA(self.model, self.poses, self.clock, np.random.default_rng(seed), noise=noise)
        self.server = serve_analyzer(self.emulator)
        self.pxa = PxaAnalyzer(self.server.resource_string, timeout_s=TCP_TIMEOUT_S)

    def close(self) -> None:
        self.pxa.close()
        self.server.close()


@pytest.fixture
def bench_quiet() -> Iterator[Bench]:
    b = Bench(noise=False)
    yield b
    b.close()


@pytest.fixture
def bench_noisy() -> Iterator[Bench]:
    b = Bench(noise=True)
    yield b
    b.close()
