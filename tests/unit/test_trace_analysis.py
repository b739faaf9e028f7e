"""analyze_trace on synthetic traces built by hand: a Gaussian RBW tone anywhere in the span on a
flat floor, so that peak and centre extraction cannot be confused."""

from __future__ import annotations

import math

import numpy as np
import pytest

from raptar_twin.backends.pxa.scpi import analyze_trace

CENTER_HZ = 60.5e9
SPAN_HZ = 10e6
RBW_HZ = 1e6
POINTS = 1001
FLOOR_DBM = -70.0
TONE_DBM = -31.0


def synthetic_trace(tone_hz: float) -> np.ndarray:
    f = CENTER_HZ + np.linspace(-SPAN_HZ / 2, SPAN_HZ / 2, POINTS)
    # Gaussian RBW filter: -3.01 dB at +-RBW/2
    tone_mw = 10 ** (TONE_DBM / 10) * np.exp(-4 * math.log(2) * ((f - tone_hz) / RBW_HZ) ** 2)
    return 10 * np.log10(tone_mw + 10 ** (FLOOR_DBM / 10))


@pytest.mark.parametrize("offset_hz", [-4.0e6, -1.5e6, 0.0, 0.73e6, 3.3e6])
def test_peak_is_the_tone_wherever_it_lies(offset_hz):
    power, freq, floor = analyze_trace(synthetic_trace(CENTER_HZ + offset_hz), CENTER_HZ, SPAN_HZ,
                                       RBW_HZ, "peak")
    assert power == pytest.approx(TONE_DBM, abs=0.01)
    assert freq == pytest.approx(CENTER_HZ + offset_hz, abs=SPAN_HZ / (POINTS - 1))
    assert floor == pytest.approx(FLOOR_DBM, abs=0.01)


def test_centre_extraction_reads_the_centre_bin_on_the_rbw_skirt():
    offset_hz = RBW_HZ  # one RBW off: exp(-4 ln 2) = -12.04 dB
    power, freq, _ = analyze_trace(synthetic_trace(CENTER_HZ + offset_hz), CENTER_HZ, SPAN_HZ,
                                   RBW_HZ, "center")
    assert freq == pytest.approx(CENTER_HZ)
    assert power == pytest.approx(TONE_DBM - 12.04, abs=0.01)


@pytest.mark.parametrize("trace,problem", [([], "empty"), ([-50.0, math.nan], "non-finite"),
                                           ([-50.0, 1e9], "outside")])
def test_malformed_traces_are_refused(trace, problem):
    with pytest.raises(ValueError, match=problem):
        analyze_trace(trace, CENTER_HZ, SPAN_HZ, RBW_HZ)
