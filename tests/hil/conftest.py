"""HIL fixtures: franky-sim as a real libfranka server on loopback, one subprocess per test.

Each server binds a random free loopback address 127.a.b.c (libfranka's port 1337 is fixed, so
the address is what must be free) and is torn down after the test, whatever happened to it. A test
may ``kill()`` it mid-motion to play a robot that vanished from the network.

Tests skip (with the reason) only when franky-sim / franky cannot run on this machine at all
(not importable, or no loopback address can be bound); a server that crashes fails the test.
"""

from __future__ import annotations

import os
import random
import selectors
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import pytest

SERVER_SCRIPT = Path(__file__).with_name("franky_sim_server.py")
STARTUP_TIMEOUT_S = 60.0  # importing mujoco + pinocchio and compiling the FR3 model
BIND_ATTEMPTS = 8
# Wrist gains for franky-sim's explicit PD (see franky_sim_server.py): damping halved for
# stability, stiffness scaled with it (kv / kp = 0.1 s on every joint); joints 1-4 as shipped.
STABLE_KP = (4500.0, 4500.0, 3500.0, 3500.0, 1000.0, 1000.0, 1000.0)
STABLE_KV = (450.0, 450.0, 350.0, 350.0, 100.0, 100.0, 100.0)


def _missing_dependency() -> str | None:
    for module in ("franky", "franky_sim", "pinocchio", "mujoco"):
        try:
            __import__(module)
        except Exception as exc:  # ImportError, or a broken native library
            return f"{module} cannot be imported here ({type(exc).__name__}: {exc})"
    return None


class FrankySim:
    """One running franky-sim server process (FR3, MuJoCo)."""

    def __init__(self, process: subprocess.Popen, host: str, err_file) -> None:
        self.process = process
        self.host = host
        self._err_file = err_file

    @property
    def url(self) -> str:
        return f"franka://{self.host}"

    @property
    def running(self) -> bool:
        return self.process.poll() is None

    def kill(self) -> None:
        """Vanish like a robot whose network cable was pulled (no clean socket shutdown)."""
        if self.running:
            self.process.send_signal(signal.SIGKILL)
        self.process.wait(timeout=10)

    def stop(self) -> None:
        if self.running:
            self.process.send_signal(signal.SIGTERM)
            try:
                self.process.wait(timeout=5)
            except subprocess.TimeoutExpired:
                self.kill()
        if self.process.stdout is not None:
            self.process.stdout.close()
        self._err_file.close()


def _read_line(process: subprocess.Popen, timeout_s: float) -> str | None:
    sel = selectors.DefaultSelector()
    sel.register(process.stdout, selectors.EVENT_READ)
    deadline = time.monotonic() + timeout_s
    try:
        while time.monotonic() < deadline:
            if sel.select(timeout=0.2):
                return process.stdout.readline().strip()
            if process.poll() is not None:
                return None
        return None
    finally:
        sel.close()


def random_loopback_host(rng: random.Random) -> str:
    return f"127.{rng.randrange(1, 255)}.{rng.randrange(0, 255)}.{rng.randrange(1, 255)}"


def start_franky_sim(initial_q, *, kp=STABLE_KP, kv=STABLE_KV,
                     seed: int | None = None) -> FrankySim:
    """Start a server on a free loopback address; pytest.skip if franky-sim cannot run here."""
    missing = _missing_dependency()
    if missing:
        pytest.skip(f"franky-sim cannot start: {missing}")
    rng = random.Random(seed if seed is not None else os.getpid() ^ time.monotonic_ns())
    last = ""
    for _ in range(BIND_ATTEMPTS):
        host = random_loopback_host(rng)
        # "--opt=value": a value starting with "-" (a negative angle) is not an option
        cmd = [sys.executable, str(SERVER_SCRIPT), f"--host={host}",
               "--initial-q=" + ",".join(f"{q:.12g}" for q in initial_q),
               "--kp=" + ",".join(f"{k:g}" for k in kp), "--kv=" + ",".join(f"{k:g}" for k in kv)]
        # stderr goes to a file: a pipe nobody drains could fill up and stall the 1 kHz loop.
        err_file = tempfile.TemporaryFile(mode="w+")
        process = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=err_file, text=True)
        line = _read_line(process, STARTUP_TIMEOUT_S)
        if line == f"READY {host}":
            return FrankySim(process, host, err_file)
        if process.poll() is None:
            process.kill()
        process.wait(timeout=10)
        err_file.seek(0)
        tail = err_file.read().strip().splitlines()
        err_file.close()
        last = f"{line or 'no READY line'}; {tail[-1] if tail else 'no stderr'}"
        if line and line.startswith("BIND_FAILED"):
            continue
        pytest.fail(f"franky-sim server crashed on start: {last}")  # our bug, not the machine's
    pytest.skip(f"franky-sim could not bind a loopback address ({BIND_ATTEMPTS} tried): {last}")


@pytest.fixture
def franky_sim_factory():
    """Start franky-sim servers (``factory(initial_q)``); all are stopped after the test."""
    servers: list[FrankySim] = []

    def factory(initial_q, **kwargs) -> FrankySim:
        server = start_franky_sim(initial_q, **kwargs)
        servers.append(server)
        return server

    yield factory
    for server in servers:
        server.stop()
