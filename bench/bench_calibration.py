"""Does calibration make the twin predict the next scan of its cell? (``calibrate`` + ``replay``)

The cell: the shipped 8 cm / 20 deg scenario (72 points) under ``semi_anechoic_lab`` with a
hidden as-built error drawn per seed (bracket 1.5 mm and 0.8 deg in random directions, chain
level -1.2 dB, DUT shifted 1 mm in x/y), stated in the scenario as known values so the twin is
built that way; the lab profile's other day draws (DUT tilt, horn roll in its clamp) stay on and
are not modelled by the calibration. Two measured scans of that cell, A and B (same day, noise
seeds 1 and 2). The calibration sees only A's journal (``calibrate`` starts from the nominal rig
and a chain level of 0).

Predictions of scan B, each an MAE over B's points:

* ``repeat_mae_db``: scan A itself (the repeat-scan MAE of the two measured scans);
* ``calibrated_replay_mae_db`` / ``uncalibrated_replay_mae_db``: the twin's expected reading at
  B's executed joints, with the calibrated profile / with the nominal rig and the profile's
  hand-set chain level (``replay``);
* ``calibrated_twin_mae_db`` / ``uncalibrated_twin_mae_db``: a new twin scan (noise seed 3) of
  the calibrated cell / of the nominal cell, compared with B like a repeat scan.

Target: each calibrated prediction at most 0.1 dB above ``repeat_mae_db``; the uncalibrated ones
larger. Writes ``bench/results/calibration.json``.

    python bench/bench_calibration.py [--seeds 3] [--scenario table4_8cm_20deg]
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import tomli_w

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _common import write_result  # noqa: E402

import raptar_twin as rt  # noqa: E402
from raptar_twin.analysis.metrics import repeat_scan_mae  # noqa: E402
from raptar_twin.scenario.as_built import profile_document, rig_fingerprint  # noqa: E402
from raptar_twin.scenario.impairments import (  # noqa: E402
    CHAIN_LEVEL_ERROR_DB,
    SEMI_ANECHOIC_LAB,
    apply_profile,
)

TARGET_EXCESS_DB = 0.1


def hidden_as_built(seed: int) -> dict:
    """Scenario fields of the hidden as-built error of ``seed`` (see the module docstring)."""
    rng = np.random.default_rng([seed, 17])

    def unit(n: int) -> np.ndarray:
        v = rng.normal(size=n)
        return v / np.linalg.norm(v)

    return {"placement": {"bracket_error_m": (1.5e-3 * unit(3)).tolist(),
                          "bracket_error_deg": (0.8 * unit(3)).tolist(),
                          "dut_offset_m": [*(1e-3 * unit(2)).tolist(), 0.0]},
            "rf": {"chain_level_error_db": -1.2}}


def one_cell(name: str, seed: int, work: Path) -> dict:
    base = rt.load_scenario(name)
    cell = apply_profile(base, SEMI_ANECHOIC_LAB, extra=hidden_as_built(seed))
    nominal = apply_profile(base, SEMI_ANECHOIC_LAB)
    t0 = time.perf_counter()
    a = rt.run_campaign(cell, out=work / "a", seed=1, rrd=False, progress=False)
    b = rt.run_campaign(cell, out=work / "b", seed=2, rrd=False, progress=False)
    t_scans = time.perf_counter() - t0
    t0 = time.perf_counter()
    cal = rt.calibrate_runs([a.run_dir], out=work / "profile.toml")
    t_cal = time.perf_counter() - t0
    calibrated = rt.apply_profile_file(nominal, cal.profile_path)
    twin_cal = rt.run_campaign(calibrated, out=work / "twin_cal", seed=3, rrd=False,
                               progress=False)
    twin_nom = rt.run_campaign(nominal, out=work / "twin_nom", seed=3, rrd=False, progress=False)

    def mae(x, y) -> float:
        return repeat_scan_mae(x.records, y.records).to_json_dict()["mae_db"]

    replay_cal = rt.replay_run(b.run_dir, profile=cal.profile_path, write=False).summary()
    # The uncalibrated belief: the nominal rig and the profile's hand-set chain level (B's own
    # scenario states the hidden truth, which replay would otherwise use).
    belief = work / "uncalibrated.toml"
    belief.write_bytes(tomli_w.dumps(profile_document(
        rt.AsBuilt(CHAIN_LEVEL_ERROR_DB), ("chain_level", "bracket_translation",
                                           "bracket_rotation", "dut_offset"),
        rig_fingerprint(cell), uncertainty={}, calibrated_from=[], created_utc="-")).encode())
    replay_nom = rt.replay_run(b.run_dir, profile=belief, write=False).summary()
    truth = rt.AsBuilt(-1.2, *(tuple(v) for v in (
        np.multiply(hidden_as_built(seed)["placement"]["bracket_error_m"], 1e3),
        hidden_as_built(seed)["placement"]["bracket_error_deg"],
        np.multiply(hidden_as_built(seed)["placement"]["dut_offset_m"], 1e3))))
    row = {"seed": seed, "points": len(a.records),
           "repeat_mae_db": mae(a, b),
           "calibrated_replay_mae_db": replay_cal["mae_db"],
           "uncalibrated_replay_mae_db": replay_nom["mae_db"],
           "calibrated_twin_mae_db": mae(twin_cal, b),
           "uncalibrated_twin_mae_db": mae(twin_nom, b),
           "truth": truth.to_json_dict(), "estimate": cal.as_built.to_json_dict(),
           "std_errors": {e.name: e.to_json_dict()["std_error"] for e in cal.estimates},
           "warnings": list(cal.warnings), "chi2_per_dof": cal.chi2_per_dof,
           "scans_wall_s": t_scans, "calibrate_wall_s": t_cal}
    row["ok"] = (row["calibrated_replay_mae_db"] <= row["repeat_mae_db"] + TARGET_EXCESS_DB
                 and row["calibrated_twin_mae_db"] <= row["repeat_mae_db"] + TARGET_EXCESS_DB
                 and row["uncalibrated_replay_mae_db"] > row["calibrated_replay_mae_db"]
                 and row["uncalibrated_twin_mae_db"] > row["calibrated_twin_mae_db"])
    return row


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=3)
    ap.add_argument("--scenario", default="table4_8cm_20deg")
    args = ap.parse_args()
    rows = []
    for seed in range(args.seeds):
        with tempfile.TemporaryDirectory() as d:
            rows.append(one_cell(args.scenario, seed, Path(d)))
        r = rows[-1]
        print(f"seed {seed}: repeat {r['repeat_mae_db']:.3f}, calibrated replay "
              f"{r['calibrated_replay_mae_db']:.3f} / twin {r['calibrated_twin_mae_db']:.3f}, "
              f"uncalibrated replay {r['uncalibrated_replay_mae_db']:.3f} / twin "
              f"{r['uncalibrated_twin_mae_db']:.3f} dB", flush=True)
    keys = ("repeat_mae_db", "calibrated_replay_mae_db", "uncalibrated_replay_mae_db",
            "calibrated_twin_mae_db", "uncalibrated_twin_mae_db")
    write_result("calibration", {
        "scenario": args.scenario, "profile": SEMI_ANECHOIC_LAB.name, "seeds": args.seeds,
        "target_excess_db": TARGET_EXCESS_DB,
        "mean": {k: float(np.mean([r[k] for r in rows])) for k in keys},
        "all_ok": all(r["ok"] for r in rows), "rows": rows})


if __name__ == "__main__":
    main()
