"""Protocol-test helpers: exact SCPI exchange scripts (pymeasure's expected_protocol idea)."""

from __future__ import annotations

import math
import os
import select
import signal
import subprocess
import sys
from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from pathlib import Path

import numpy as np
import pytest

from raptar_twin.backends.clock import SimClock
from raptar_twin.backends.pxa.driver import SIM_RESOURCE, PxaAnalyzer
from raptar_twin.backends.pxa.emulator import StaticPoseSource, VirtualPXA, standalone_emulator
from raptar_twin.backends.pxa.server import serve_analyzer
from raptar_twin.rf import RfConfig, build_rf_model

Exchange = tuple[str, "str | None"]  # (command sent, response received; None for a write)
NO_ERROR = (":SYST:ERR?", '+0,"No error"')
DUT_POS_M = np.array([0.44, 0.17, 0.1225])  # DUT antenna reference point, released lab scripts
SIM_TIMEOUT_S = 1.0
TCP_TIMEOUT_S = 2.0
ROOT = Path(__file__).resolve().parents[2]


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


@contextmanager
def serve_analyzer_process(seed: int = 0) -> Iterator[str]:
    """``raptar-twin serve-analyzer --port 0`` in its own process, as a lab would start it; yields
    the resource string it prints and stops it with Ctrl-C (it must exit 0)."""
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    proc = subprocess.Popen([sys.executable, "-m", "raptar_twin", "serve-analyzer", "--port", "0",
                             "--seed", str(seed)], stdout=subprocess.PIPE, text=True, env=env, cwd=ROOT)
    try:
        ready, _, _ = select.select([proc.stdout], [], [], 60.0)
        assert ready, "serve-analyzer printed no resource line within 60 s"
        resource = proc.stdout.readline().strip()
        assert resource.startswith("TCPIP0::127.0.0.1::") and resource.endswith("::SOCKET"), resource
        yield resource
    finally:
        proc.send_signal(signal.SIGINT)
        try:
            assert proc.wait(timeout=20) == 0
        finally:
            if proc.poll() is None:
                proc.kill()
                proc.wait()


def standalone_tone_dbm(seed: int = 0) -> float:
    """The twin's noise-free reading at serve-analyzer's poses (probe 5 cm above the DUT)."""
    T_probe, T_dut = standalone_emulator(seed).pose_source.true_poses()
    return float(build_rf_model(RfConfig()).received_power_dbm(T_probe, T_dut, None))
