"""The ``raptar-twin`` tool commands beside campaigns: the planner comparison and the
virtual analyzer served over raw SCPI/TCP.
"""

from __future__ import annotations

import argparse
import threading

from raptar_twin.cli.inputs import CLI, checked_planner
from raptar_twin.cli.output import emit_json, fmt_value
from raptar_twin.errors import ScenarioError
from raptar_twin.exit_codes import EXIT_OK


def cmd_bench_planners(args: argparse.Namespace) -> int:
    from raptar_twin.motion.planner_comparison import bench_planners
    from raptar_twin.scenario.loader import load_scenario

    scenarios = [load_scenario(p) for p in args.scenarios]
    names = [checked_planner(n.strip()) for n in args.planners.split(",") if n.strip()] \
        if args.planners else ["RRTConnect", "BITstar", "PRMstar"]
    rows = bench_planners(scenarios, names, timeout_s=args.timeout_s, max_points=args.max_points)
    if args.json:
        emit_json({"rows": [r.to_json_dict() for r in rows]})
    else:
        print(f"{'planner':<14}{'mean s':>10}{'median s':>10}{'success':>9}{'path rad':>10}")
        for r in rows:
            print(f"{r.planner:<14}{fmt_value(r.time_mean_s):>10}{fmt_value(r.time_median_s):>10}"
                  f"{r.success_rate:>9.1%}{fmt_value(r.path_length_rad_mean):>10}")
    return EXIT_OK


def cmd_serve_analyzer(args: argparse.Namespace,
                       stop_event: threading.Event | None = None) -> int:
    from raptar_twin.backends.pxa.emulator import standalone_emulator
    from raptar_twin.backends.pxa.server import serve_analyzer

    if not 0 <= args.port <= 65535:
        raise ScenarioError(CLI, "--port", f"must be in 0..65535, got {args.port}")
    try:
        server = serve_analyzer(standalone_emulator(args.seed), args.host, args.port)
    except OSError as exc:  # busy port, unknown host, no permission
        raise ScenarioError(CLI, "--host/--port", f"cannot listen on {args.host}:{args.port}: "
                            f"{exc.strerror or exc}") from None
    print(server.resource_string, flush=True)
    stop = stop_event if stop_event is not None else threading.Event()
    try:
        while not stop.wait(0.2):
            pass
    except KeyboardInterrupt:
        pass
    finally:
        server.close()
    return EXIT_OK
