"""The ``[rig.dut.emission]`` table: a CW tone (the default) or an FMCW radar's chirps, from a
preset (``preset = "bgt60tr13c"``) with any field overridden, and the checks that tie the
emission to the probe, the analyzer's settings and the swept-analyzer model."""

from __future__ import annotations

from dataclasses import replace

from raptar_twin.analyzer_limits import MIXER_BANDS_HZ, auto_sweep_time_s, lo_sweep_rate_hz_per_s
from raptar_twin.errors import ScenarioError
from raptar_twin.rf.config import RfConfig
from raptar_twin.rf.emission import EMISSION_KINDS, EMISSION_PRESETS, Emission
from raptar_twin.scenario.acquisition_spec import AcquisitionSpec
from raptar_twin.scenario.probe_spec import ProbeSpec
from raptar_twin.toml_table import REQUIRED, Table

FMCW_FIELDS = ("start_hz", "stop_hz", "chirp_duration_s", "chirp_repetition_s",
               "chirps_per_frame", "frame_period_s", "tx_power_dbm")
#: The swept-analyzer model treats a chirp as an endless linear FM crossing the Gaussian RBW
#: filter: the filter's response (~1/RBW long) and the crossing (RBW / rate long) must both be
#: short against the chirp. Below this many RBW periods per chirp, or RBW widths per chirp
#: bandwidth, the chirp's switched edges dominate the trace and the model does not hold.
MIN_CHIRP_RBW_PERIODS = 10.0
MIN_CHIRP_RBW_WIDTHS = 10.0
#: Each chirp must outrun the analyzer's LO (cross each sweep once): its rate at least this
#: many times the LO's sweep rate at the acquisition's (auto-coupled) sweep time.
MIN_CHIRP_TO_LO_RATE = 2.0


def read_emission(t: Table) -> Emission:
    """The emission of ``[rig.dut.emission]`` (a missing table: the CW tone)."""
    preset_name = t.string("preset", "", choices=("", *EMISSION_PRESETS))
    kind = t.string("kind", "fmcw" if preset_name else "cw", choices=EMISSION_KINDS)
    if kind == "cw":
        stray = next((k for k in ("preset", *FMCW_FIELDS) if t.has(k)), None)
        if stray is not None:
            raise t.error(stray, 'only read with kind = "fmcw"; a CW tone sits at [rf] freq_hz '
                          'with the [rf] transmit power')
        return t.finished(Emission())
    base = EMISSION_PRESETS.get(preset_name)

    def default(name: str):
        return REQUIRED if base is None else getattr(base, name)

    emission = Emission(
        kind="fmcw",
        start_hz=t.number("start_hz", default("start_hz"), gt=0.0),
        stop_hz=t.number("stop_hz", default("stop_hz"), gt=0.0),
        chirp_duration_s=t.number("chirp_duration_s", default("chirp_duration_s"), gt=0.0,
                                  le=1.0),
        chirp_repetition_s=t.number("chirp_repetition_s", default("chirp_repetition_s"),
                                    gt=0.0, le=1.0),
        chirps_per_frame=t.number("chirps_per_frame", default("chirps_per_frame"),
                                  integer=True, ge=1, le=65535),
        frame_period_s=t.number("frame_period_s", default("frame_period_s"), gt=0.0, le=60.0),
        tx_power_dbm=t.number("tx_power_dbm", None, ge=-60.0, le=40.0),
    )
    _check_timeline(t, emission)
    return t.finished(emission)


def _check_timeline(t: Table, e: Emission) -> None:
    if e.stop_hz <= e.start_hz:
        raise t.error("stop_hz", f"{e.stop_hz:g} Hz must exceed start_hz ({e.start_hz:g} Hz): "
                      "the model's chirps ramp up")
    if e.chirp_duration_s > e.chirp_repetition_s:
        raise t.error("chirp_duration_s", f"{e.chirp_duration_s:g} s is longer than "
                      f"chirp_repetition_s ({e.chirp_repetition_s:g} s): a duty cycle above 1")
    frame_s = e.chirps_per_frame * e.chirp_repetition_s
    if frame_s > e.frame_period_s * (1.0 + 1e-9):
        raise t.error("frame_period_s", f"{e.frame_period_s:g} s is shorter than the frame's "
                      f"{e.chirps_per_frame} chirps x {e.chirp_repetition_s:g} s = {frame_s:g} s:"
                      " a duty cycle above 1")


def apply_emission_power(source: str, emission: Emission, rf_table: dict, rf: RfConfig) -> RfConfig:
    """The RF configuration with the emission's transmit power (given once, here or in [rf])."""
    if emission.tx_power_dbm is None:
        return rf
    if isinstance(rf_table, dict) and "tx_power_dbm" in rf_table:
        raise ScenarioError(source, "rig.dut.emission.tx_power_dbm",
                            "the transmit power is also set in [rf] tx_power_dbm; set it once")
    return replace(rf, tx_power_dbm=emission.tx_power_dbm)


def check_emission(source: str, emission: Emission, probe: ProbeSpec,
                   acquisition: AcquisitionSpec, rf: RfConfig) -> None:
    """An FMCW chirp lies in the probe's and the mixer's bands, contains the link budget's
    frequency and stays within what the swept-analyzer model supports; one line otherwise."""
    if not emission.fmcw:
        return
    where = "rig.dut.emission"
    mixer_hz = MIXER_BANDS_HZ[probe.mixer_band]
    for what, (lo, hi) in ((f"the {probe.band} probe's waveguide band", probe.band_hz),
                           (f"the {probe.mixer_band}-band mixer's band", mixer_hz)):
        for key, f_hz in (("start_hz", emission.start_hz), ("stop_hz", emission.stop_hz)):
            if not lo <= f_hz <= hi:
                raise ScenarioError(source, f"{where}.{key}",
                                    f"the chirp's {f_hz / 1e9:g} GHz is outside {what} "
                                    f"{lo / 1e9:g}-{hi / 1e9:g} GHz")
    if not emission.start_hz <= rf.freq_hz <= emission.stop_hz:
        raise ScenarioError(source, "rf.freq_hz", f"{rf.freq_hz / 1e9:g} GHz (where the link "
                            f"budget is evaluated) is outside the chirp {emission.start_hz / 1e9:g}"
                            f"-{emission.stop_hz / 1e9:g} GHz")
    rbw = acquisition.rbw_hz
    if emission.chirp_duration_s * rbw < MIN_CHIRP_RBW_PERIODS:
        raise ScenarioError(source, f"{where}.chirp_duration_s",
                            f"a {emission.chirp_duration_s * 1e6:g} us chirp is faster than the "
                            f"model supports at acquisition.rbw_hz {rbw:g}: it needs at least "
                            f"{MIN_CHIRP_RBW_PERIODS:g} / RBW = "
                            f"{MIN_CHIRP_RBW_PERIODS / rbw * 1e6:g} us")
    if emission.bandwidth_hz < MIN_CHIRP_RBW_WIDTHS * rbw:
        raise ScenarioError(source, f"{where}.stop_hz",
                            f"a {emission.bandwidth_hz:g} Hz chirp is narrower than the model "
                            f"supports at acquisition.rbw_hz {rbw:g}: at least "
                            f"{MIN_CHIRP_RBW_WIDTHS:g} RBW")
    a = acquisition
    lo_rate = lo_sweep_rate_hz_per_s(a.span_hz, a.sweep_points, auto_sweep_time_s(
        a.span_hz, rbw, a.vbw_hz, a.sweep_points))
    if emission.chirp_rate_hz_per_s < MIN_CHIRP_TO_LO_RATE * lo_rate:
        raise ScenarioError(source, f"{where}.chirp_duration_s",
                            f"the chirp ramps at {emission.chirp_rate_hz_per_s:g} Hz/s, slower "
                            f"than the model supports: at least {MIN_CHIRP_TO_LO_RATE:g} x the "
                            f"analyzer's LO sweep rate ({lo_rate:g} Hz/s with the [acquisition] span, RBW, VBW "
                            "and points)")
