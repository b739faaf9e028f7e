"""The band rule: observed range over seeds widened by max(2 sigma, floor), peaks as observed."""

from __future__ import annotations

import statistics

import pytest

from raptar_twin.studies.bands import MARGIN_FLOOR, SIGMA_FACTOR, suggest_bands


def test_band_is_the_range_widened_by_two_sigma_or_the_floor():
    maes = [1.00, 1.10, 1.30]
    runs = [{"mae_db": m, "pearson": 0.99, "peak_theta_deg": t, "max_prx_dbm": None}
            for m, t in zip(maes, (10.0, 20.0, 10.0))]
    bands = suggest_bands(runs)
    margin = SIGMA_FACTOR * statistics.stdev(maes)  # 0.31 dB > the 0.05 dB floor
    assert bands["mae_db"][0] == pytest.approx(1.00 - margin, abs=0.01)
    assert bands["mae_db"][1] == pytest.approx(1.30 + margin, abs=0.01)
    assert bands["mae_db"][0] <= 1.00 - margin and bands["mae_db"][1] >= 1.30 + margin  # outward
    # identical values: the floor; rho stays inside [-1, 1]
    assert bands["pearson"] == (pytest.approx(0.99 - MARGIN_FLOOR["pearson"]),
                                pytest.approx(0.99 + MARGIN_FLOOR["pearson"]))
    assert bands["peak_theta_deg"] == (10.0, 20.0)
    assert "max_prx_dbm" not in bands  # never measured


def test_every_seed_lies_inside_its_band():
    runs = [{"mae_db": 1.0 + 0.01 * i, "rmse_db": 2.0 - 0.02 * i, "pearson": 0.999 + 0.0002 * i}
            for i in range(5)]
    bands = suggest_bands(runs)
    for run in runs:
        for metric, (low, high) in bands.items():
            assert low <= run[metric] <= high
    assert bands["pearson"][1] <= 1.0
