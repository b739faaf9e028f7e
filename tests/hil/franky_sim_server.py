"""Run one franky-sim FR3 (MuJoCo) as a real libfranka server on a loopback address.

Started as a subprocess by ``tests/hil/conftest.py`` so a test can stop it mid-motion exactly as
a lab robot drops off the network (SIGKILL: no goodbye on the socket). libfranka always talks to
TCP port 1337 (plus 1338 for the gripper), so "a free port" means a free loopback *address*
127.a.b.c; the parent picks one and retries elsewhere if this process reports BIND_FAILED.

Protocol on stdout: one line ``READY <host>`` once the server accepts connections, or
``BIND_FAILED <reason>`` (exit 3). SIGTERM/SIGINT stop the control loop cleanly.

Joint gains: franky-sim 1.0.4 applies its joint PD torques explicitly (``qfrc_applied``) at 1 ms,
and its default wrist damping kv = 200 N m s/rad on joint 7 (~0.076 kg m^2 with armature) is past
the explicit-Euler bound kv * dt / I < 2 (2.6), so the wrist limit-cycles at ~0.1 rad/s and never
settles (joint 5 sits at 1.95, on the edge). ``--kp/--kv`` let the fixture halve the wrist damping
(kv * dt / I ~ 1.0-1.3: stable) and scale the wrist stiffness with it, keeping kv / kp = 0.1 s on
every joint: franky-sim's PD has no velocity feed-forward, so each joint lags its command by
(kv / kp) * velocity, and equal ratios keep the measured arm on the commanded straight edge
(unequal ones bend it by ~1e-2 rad). A simulator-stability fix; the robot stays franky-sim's FR3.
"""

from __future__ import annotations

import argparse
import logging
import signal
import sys


def _floats(text: str, n: int) -> tuple[float, ...]:
    values = tuple(float(v) for v in text.split(","))
    if len(values) != n:
        raise argparse.ArgumentTypeError(f"expected {n} comma-separated numbers, got {len(values)}")
    return values


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--host", required=True, help="loopback address to bind (port 1337)")
    parser.add_argument("--initial-q", required=True, type=lambda s: _floats(s, 7))
    parser.add_argument("--kp", default=None, type=lambda s: _floats(s, 7))
    parser.add_argument("--kv", default=None, type=lambda s: _floats(s, 7))
    parser.add_argument("--realtime", type=float, default=1.0,
                        help="speed factor of the 1 kHz loop (1 = wall-clock rate)")
    args = parser.parse_args(argv)
    logging.basicConfig(level=logging.ERROR)

    from franky_sim import SimulationServer
    from franky_sim.mujoco_simulator import (
        MUJOCO_DEFAULT_KP,
        MUJOCO_DEFAULT_KV,
        MujocoSimulator,
    )

    kp = args.kp if args.kp is not None else MUJOCO_DEFAULT_KP
    kv = args.kv if args.kv is not None else MUJOCO_DEFAULT_KV
    with MujocoSimulator(enable_visualization=False) as sim:
        sim.add_robot(initial_q=args.initial_q, kp=kp, kv=kv)
        server = SimulationServer(sim, hostname_candidates=[args.host])
        try:
            server.init()
        except OSError as exc:
            print(f"BIND_FAILED {exc}", flush=True)
            return 3

        def _stop(signum, frame):
            server.running = False

        signal.signal(signal.SIGTERM, _stop)
        signal.signal(signal.SIGINT, _stop)
        print(f"READY {args.host}", flush=True)
        try:
            server.running = True
            while server.running:
                server.run_once(realtime=args.realtime)
        finally:
            server.cleanup()
    return 0


if __name__ == "__main__":
    sys.exit(main())
