"""Record how an FMCW DUT's MAX-HOLD trace fills, on the real PXA or on the twin, as a CSV.

Lab day: with the probe held over the DUT on boresight, run it against the real analyzer and
against the twin with the same scenario; the two curves (fraction of the band's buckets within
0.5 dB of their final level against sweeps) show whether the twin's fill model holds there.

Usage: record_fmcw_fill.py SCENARIO --analyzer RESOURCE|twin [--radius-m R] [--seconds S]
       [--reads N] [--out fill.csv]
"""

from __future__ import annotations

import argparse
import sys

import numpy as np

from raptar_twin.backends.clock import SimClock, WallClock
from raptar_twin.backends.pxa.driver import PxaAnalyzer
from raptar_twin.backends.pxa.emulator import StaticPoseSource, VirtualPXA
from raptar_twin.backends.pxa.server import serve_analyzer
from raptar_twin.campaign.controller import analyzer_settings, occupied_band_hz
from raptar_twin.errors import RaptarError
from raptar_twin.files import write_text_atomic
from raptar_twin.geometry import make_transform, probe_pose
from raptar_twin.rf import build_rf_model
from raptar_twin.scenario.loader import load_scenario
from raptar_twin.studies.fill_record import record_fill


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("scenario")
    p.add_argument("--analyzer", required=True, help="VISA resource, or twin")
    p.add_argument("--radius-m", type=float, default=0.08, help="probe on boresight (twin)")
    p.add_argument("--seconds", type=float, default=20.0, help="the hold; the last read")
    p.add_argument("--reads", type=int, default=80, help="reads, log-spaced over the hold")
    p.add_argument("--out", default="fill.csv")
    args = p.parse_args()
    try:
        scenario = load_scenario(args.scenario)
        band = occupied_band_hz(scenario)
        if band is None:
            raise SystemExit(f"error: {args.scenario}: rig.dut.emission: not an FMCW DUT in the span")
        reads = tuple(float(t) for t in np.unique(np.geomspace(0.01, args.seconds, args.reads)))
        server = None
        if args.analyzer == "twin":
            clock = SimClock()
            T_dut = make_transform(None, list(scenario.rig.sphere_centre_m))
            poses = StaticPoseSource(probe_pose(T_dut, 0.0, 0.0, args.radius_m), T_dut)
            emulator = VirtualPXA(build_rf_model(scenario.rf, base_dir=scenario.base_dir), poses,
                                  clock, np.random.default_rng(0),
                                  emission=scenario.rig.dut.emission)
            server = serve_analyzer(emulator)
            resource = server.resource_string
        else:
            clock, resource = WallClock(), args.analyzer
        pxa = PxaAnalyzer(resource, timeout_s=scenario.acquisition.timeout_s)
        try:
            record = record_fill(pxa, analyzer_settings(scenario), band, clock, reads)
        finally:
            pxa.close()
            if server is not None:
                server.close()
    except RaptarError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    rows = ["time_s,sweeps,fill_fraction"] + [
        f"{t:.6g},{n},{f:.4f}" for t, n, f in zip(record.times_s, record.sweeps, record.fill_fraction)]
    write_text_atomic(args.out, "\n".join(rows) + "\n")
    print(f"{args.out}: {len(rows) - 1} reads, sweep time {record.sweep_time_s:g} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
