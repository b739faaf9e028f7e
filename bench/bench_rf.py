"""RF twin speed: RfModel evaluation, virtual-PXA acquisition in process and through the driver.

Prints and writes bench/results/rf.json. Also records the default levels at the published radii.
Run: python bench/bench_rf.py
"""

from __future__ import annotations

import statistics
import time

import numpy as np
from _common import write_result

from raptar_twin.backends.clock import SimClock
from raptar_twin.backends.pxa.driver import PxaAnalyzer
from raptar_twin.backends.pxa.emulator import StaticPoseSource, VirtualPXA
from raptar_twin.backends.pxa.scpi import AnalyzerSettings
from raptar_twin.backends.pxa.server import serve_analyzer
from raptar_twin.geometry import make_transform, probe_pose
from raptar_twin.rf import RfConfig, build_rf_model

DUT = make_transform(None, [0.44, 0.17, 0.1225])


def timed_ms(fn, repeats: int) -> float:
    samples = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        samples.append((time.perf_counter() - t0) * 1e3)
    return statistics.median(samples)


def main() -> None:
    model = build_rf_model(RfConfig())
    T_probe = probe_pose(DUT, 30.0, 20.0, 0.05)
    eval_ms = timed_ms(lambda: model.received_power_dbm(T_probe, DUT), 500)

    levels = {}
    for r in (0.04, 0.05, 0.08, 0.15):
        boresight = model.received_power_dbm(probe_pose(DUT, 0.0, 0.0, r), DUT)
        peak, theta, phi = max((model.received_power_dbm(probe_pose(DUT, p, t, r), DUT), t, p)
                               for t in range(0, 61, 5) for p in range(0, 360, 15))
        levels[f"{r * 100:g}cm"] = {"boresight_dbm": round(boresight, 2), "peak_dbm": round(peak, 2),
                                    "peak_theta_deg": theta, "peak_phi_deg": phi}

    clock = SimClock()
    emulator = VirtualPXA(model, StaticPoseSource(probe_pose(DUT, 0.0, 0.0, 0.05), DUT), clock,
                          np.random.default_rng(0))
    with serve_analyzer(emulator) as server, PxaAnalyzer(server.resource_string) as pxa:
        results = {}
        for fmt in ("ASC", "REAL,32"):
            pxa.configure(AnalyzerSettings(data_format=fmt))
            results[fmt] = timed_ms(lambda: pxa.acquire(20.0, clock), 50)
    write_result("rf", {
        "rf_model_eval_ms_median": round(eval_ms, 4),
        "tcp_acquire_20s_dwell_ms_median": {k: round(v, 3) for k, v in results.items()},
        "sim_time_per_acquire_s": 20.0,
        "default_levels": levels,
    })


if __name__ == "__main__":
    main()
