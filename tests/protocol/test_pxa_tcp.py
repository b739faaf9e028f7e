"""The real driver, through pyvisa-py over a real TCP socket, against the virtual PXA."""

from __future__ import annotations

import math

import numpy as np
import pytest

from raptar_twin.backends.protocols import SpectrumAnalyzer
from raptar_twin.backends.pxa.scpi import AnalyzerSettings
from raptar_twin.rf.noise import noise_floor_dbm

from .conftest import probe_on_boresight

NOISE_OFF_TOL_DB = 0.01
NOISE_ON_TOL_DB = 0.5
DWELL_S = 20.0  # the published dwell


def test_driver_is_a_spectrum_analyzer(bench_quiet):
    assert isinstance(bench_quiet.pxa, SpectrumAnalyzer)
    assert bench_quiet.server.resource_string == f"TCPIP0::127.0.0.1::{bench_quiet.server.port}::SOCKET"
    assert bench_quiet.server.port > 0


@pytest.mark.parametrize("fmt", ["ASC", "REAL,32"])
def test_configure_read_back_acquire_matches_the_rf_model_noise_off(bench_quiet, fmt):
    b = bench_quiet
    assert "N9030B" in b.pxa.identify()
    settings = AnalyzerSettings(data_format=fmt)
    b.pxa.configure(settings)
    assert b.pxa.read_settings() == settings
    for r in (0.04, 0.05, 0.08, 0.15):
        T_probe, T_dut = probe_on_boresight(r)
        b.poses.set_poses(T_probe, T_dut)
        t0 = b.clock.now_s()
        a = b.pxa.acquire(DWELL_S, b.clock)
        expected = b.model.received_power_dbm(T_probe, T_dut, None)
        assert a.power_dbm == pytest.approx(expected, abs=NOISE_OFF_TOL_DB)
        assert a.freq_hz == pytest.approx(b.model.config.freq_hz)
        assert len(a.trace_dbm) == settings.sweep_points
        assert a.snr_db > 30.0
        # the dwell and the held sweeps advanced the twin clock, not the wall clock
        assert a.started_s == t0 and a.finished_s == pytest.approx(t0 + DWELL_S)


def test_acquire_matches_the_rf_model_noise_on(bench_noisy):
    b = bench_noisy
    b.pxa.configure(AnalyzerSettings())
    T_probe, T_dut = probe_on_boresight(0.05)
    expected = b.model.received_power_dbm(T_probe, T_dut, None)
    powers = np.array([b.pxa.acquire(DWELL_S, b.clock).power_dbm for _ in range(5)])
    assert np.max(np.abs(powers - expected)) < NOISE_ON_TOL_DB
    assert np.ptp(powers) > 0.005  # noise, drift and jitter really are on


def test_power_follows_the_true_pose(bench_quiet):
    """Crossed polarization (probe rolled 90 deg): the reading drops to the model's crossed level,
    which at -60 dBm sits only 10 dB above the (noise-free, mean) floor that adds to it."""
    b = bench_quiet
    b.pxa.configure(AnalyzerSettings())
    T_probe, T_dut = probe_on_boresight(0.05, roll_rad=math.pi / 2)
    b.poses.set_poses(T_probe, T_dut)
    crossed = b.pxa.acquire(1.0, b.clock).power_dbm
    model_dbm = b.model.received_power_dbm(T_probe, T_dut, None)
    floor_dbm = noise_floor_dbm(b.model.config.danl_dbm_per_hz, AnalyzerSettings().rbw_hz)
    expected = 10 * math.log10(10 ** (model_dbm / 10) + 10 ** (floor_dbm / 10))
    assert crossed == pytest.approx(expected, abs=NOISE_OFF_TOL_DB)
    assert crossed - model_dbm > 0.3  # the floor is really there


def test_marker_at_fc_extraction(bench_quiet):
    from raptar_twin.backends.pxa.driver import PxaAnalyzer

    b = bench_quiet
    with PxaAnalyzer(b.server.resource_string, timeout_s=2.0, power_extraction="center") as pxa:
        pxa.configure(AnalyzerSettings(center_hz=60.501e9))  # tone 1 MHz = 1 RBW below the centre
        a = pxa.acquire(1.0, b.clock)
    # the point at fc sits one RBW off the Gaussian RBW filter peak: 12 dB down (exp(-4 ln2) = -12.04 dB)
    peak = b.model.received_power_dbm(*probe_on_boresight(0.05), None)
    assert a.freq_hz == pytest.approx(60.501e9)
    assert a.power_dbm == pytest.approx(peak - 12.04, abs=0.05)


@pytest.mark.parametrize("offset_hz", [-3.0e6, -1.37e6, 0.5e6, 2.2e6])
def test_peak_extraction_finds_an_off_centre_tone(bench_quiet, offset_hz):
    """The DUT's tone away from the analyzer's centre (a radar a few MHz off its nominal
    frequency): "peak" reads the tone's level at the tone, not the centre bin."""
    b = bench_quiet
    tone_hz = b.model.config.freq_hz
    settings = AnalyzerSettings(center_hz=tone_hz - offset_hz)
    b.pxa.configure(settings)
    a = b.pxa.acquire(1.0, b.clock)
    expected = b.model.received_power_dbm(*probe_on_boresight(0.05), None)
    bin_hz = settings.span_hz / (settings.sweep_points - 1)
    assert a.freq_hz == pytest.approx(tone_hz, abs=bin_hz)
    assert a.power_dbm == pytest.approx(expected, abs=NOISE_OFF_TOL_DB)
    centre_bin = a.trace_dbm[settings.sweep_points // 2]
    assert a.power_dbm - centre_bin > 3.0  # the centre bin is well down the RBW skirt


@pytest.mark.parametrize("fmt", ["ASC", "REAL,32"])
@pytest.mark.parametrize("offset_hz", [0.0, 1.37e6])
def test_marker_and_trace_power_agree_noise_off(bench_quiet, fmt, offset_hz):
    """power_from = "marker" (peak search on the instrument) reads what the trace analysis reads,
    within 0.01 dB, at the same frequency, over pyvisa-py and the real socket."""
    b = bench_quiet
    center_hz = b.model.config.freq_hz - offset_hz
    readings = {}
    for source in ("trace", "marker"):
        settings = AnalyzerSettings(center_hz=center_hz, data_format=fmt, power_from=source)
        b.pxa.configure(settings)
        assert b.pxa.read_settings() == settings
        readings[source] = b.pxa.acquire(1.0, b.clock)
    trace, marker = readings["trace"], readings["marker"]
    expected = b.model.received_power_dbm(*probe_on_boresight(0.05), None)
    assert marker.power_dbm == pytest.approx(trace.power_dbm, abs=NOISE_OFF_TOL_DB)
    assert marker.power_dbm == pytest.approx(expected, abs=NOISE_OFF_TOL_DB)
    assert marker.freq_hz == pytest.approx(trace.freq_hz, abs=1.0)
    assert marker.noise_floor_dbm == pytest.approx(trace.noise_floor_dbm, abs=NOISE_OFF_TOL_DB)
    assert b.pxa.pop_errors() == []


def test_marker_at_fc_agrees_with_the_trace_point_at_fc(bench_quiet):
    from raptar_twin.backends.pxa.driver import PxaAnalyzer

    b = bench_quiet
    readings = {}
    with PxaAnalyzer(b.server.resource_string, timeout_s=2.0, power_extraction="center") as pxa:
        for source in ("trace", "marker"):
            pxa.configure(AnalyzerSettings(center_hz=60.501e9, power_from=source))
            readings[source] = pxa.acquire(1.0, b.clock)
    assert readings["marker"].freq_hz == pytest.approx(60.501e9)
    assert readings["marker"].power_dbm == pytest.approx(readings["trace"].power_dbm, abs=NOISE_OFF_TOL_DB)
