"""[rig.dut.emission]: a CW tone by default, an FMCW radar from the bgt60tr13c preset or written
out; each bad input one ScenarioError naming the field, and from the CLI one line, exit 2,
nothing written."""

from __future__ import annotations

import pytest

from raptar_twin.errors import ScenarioError
from raptar_twin.rf.emission import BGT60TR13C, Emission
from raptar_twin.scenario.as_built import rig_fingerprint
from raptar_twin.scenario.spec import parse_scenario
from tests.cli_helpers import run_cli

GRID = '''name = "radar_dut"
[grid]
[[grid.shells]]
radius_m = 0.08
dphi_deg = 90
theta_deg = [0, 30]
'''
PRESET = '[rig.dut.emission]\npreset = "bgt60tr13c"\n'


def parse(extra: str = ""):
    return parse_scenario(GRID + extra, "radar.toml")


def refused(extra: str, field: str, problem: str) -> None:
    with pytest.raises(ScenarioError) as info:
        parse(extra)
    assert info.value.field == field, str(info.value)
    assert problem in str(info.value), str(info.value)


def test_cw_is_the_default_and_keeps_the_rig_fingerprint():
    plain = parse()
    assert plain.rig.dut.emission == Emission() and not plain.rig.dut.emission.fmcw
    spelled = parse('[rig.dut]\n[rig.dut.emission]\nkind = "cw"\n')
    assert spelled.rig.dut.emission == Emission()
    assert rig_fingerprint(spelled) == rig_fingerprint(parse("[rig.dut]\n"))
    assert rig_fingerprint(parse(PRESET)) != rig_fingerprint(spelled)


def test_the_preset_is_infineons_example_configuration_and_fields_override_it():
    e = parse(PRESET).rig.dut.emission
    assert e == BGT60TR13C
    assert (e.start_hz, e.stop_hz, e.chirps_per_frame) == (58.5e9, 62.5e9, 32)
    assert e.chirp_repetition_s == pytest.approx(299.787e-6)
    assert e.frame_period_s == pytest.approx(30.0446e-3)
    # duty cycle: 32 chirps x 32 us in a 30.0446 ms frame
    assert e.duty_cycle == pytest.approx(32 * 32e-6 / 30.0446e-3)
    assert e.frame_gap_s == pytest.approx(30.0446e-3 - 32 * 299.787e-6)
    s = parse(PRESET + "chirps_per_frame = 64\ntx_power_dbm = 3.0\n")
    assert s.rig.dut.emission.chirps_per_frame == 64
    assert s.rig.dut.emission.start_hz == 58.5e9
    assert s.rf.tx_power_dbm == 3.0  # the link budget transmits the emission's power


def test_a_written_out_fmcw_needs_every_timing_field():
    full = ('[rig.dut.emission]\nkind = "fmcw"\nstart_hz = 59e9\nstop_hz = 62e9\n'
            'chirp_duration_s = 1e-4\nchirp_repetition_s = 1e-4\nchirps_per_frame = 10\n'
            'frame_period_s = 1e-3\n')
    e = parse(full).rig.dut.emission
    assert e.duty_cycle == pytest.approx(1.0) and e.chirp_rate_hz_per_s == pytest.approx(3e13)
    refused(full.replace("frame_period_s = 1e-3\n", ""), "rig.dut.emission.frame_period_s",
            "missing required field")


@pytest.mark.parametrize("extra, field, problem", [
    ('kind = "cw"\nstart_hz = 59e9\n', "rig.dut.emission.start_hz", 'only read with kind = "fmcw"'),
    ("stop_hz = 76e9\n", "rig.dut.emission.stop_hz", "outside the WR-15 probe's waveguide band"),
    ("start_hz = 49e9\n", "rig.dut.emission.start_hz", "outside the WR-15 probe's"),
    ("chirp_duration_s = 4e-4\n", "rig.dut.emission.chirp_duration_s", "a duty cycle above 1"),
    ("chirps_per_frame = 200\n", "rig.dut.emission.frame_period_s", "a duty cycle above 1"),
    ("chirp_duration_s = 5e-6\n", "rig.dut.emission.chirp_duration_s",
     "faster than the model supports"),
    ("chirp_duration_s = 0.5\nchirp_repetition_s = 0.5\nchirps_per_frame = 1\n"
     "frame_period_s = 1.0\n", "rig.dut.emission.chirp_duration_s",
     "slower than the model supports"),
    ("stop_hz = 58e9\n", "rig.dut.emission.stop_hz", "must exceed start_hz"),
    ("start_hz = 61e9\n", "rf.freq_hz", "outside the chirp"),
    ("chirps_per_frame = 1.5\n", "rig.dut.emission.chirps_per_frame", "must be an integer"),
    ("ramp = 1\n", "rig.dut.emission.ramp", "unknown field"),
    ('preset = "bgt60"\n', "rig.dut.emission.preset", "bgt60tr13c"),
])
def test_bad_emissions_are_refused_naming_the_field(extra, field, problem):
    refused(PRESET.replace('preset = "bgt60tr13c"\n', "") + (
        extra if extra.startswith(("kind", "preset")) else 'preset = "bgt60tr13c"\n' + extra),
        field, problem)


def test_the_transmit_power_is_set_once():
    refused("[rf]\ntx_power_dbm = 4.0\n" + PRESET + "tx_power_dbm = 3.0\n",
            "rig.dut.emission.tx_power_dbm", "set it once")


def test_the_cli_refuses_a_bad_emission_in_one_line_and_writes_nothing(tmp_path):
    path = tmp_path / "radar.toml"
    path.write_text(GRID + PRESET + "chirps_per_frame = 200\n")
    out = tmp_path / "runs"
    proc = run_cli("run", path, "--out", out, timeout_s=120)
    assert proc.returncode == 2, proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in proc.stderr
    assert lines[0].startswith(f"error: {path}: rig.dut.emission.frame_period_s:")
    assert not out.exists()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["radar.toml"]


def test_the_adaptive_dwell_waits_for_the_chirps_band_unless_told_the_tones_rule():
    from raptar_twin.campaign.controller import converged_dwell

    adaptive = '[acquisition]\ndwell = "adaptive"\nspan_hz = 100e6\n'
    assert converged_dwell(parse(adaptive)).band_hz is None  # a tone: the reading's rule
    fmcw = converged_dwell(parse(PRESET + adaptive))
    assert fmcw.band_hz == (60.45e9, 60.55e9)  # the chirp fills the whole span
    edge = converged_dwell(parse(PRESET + adaptive.replace("100e6", "4e9")
                                 + "center_freq_hz = 62e9\n"))
    assert edge.band_hz == (60e9, 62.5e9)  # the span beyond the chirp's stop holds no chirp
    peak = converged_dwell(parse(PRESET + adaptive + 'dwell_converged_on = "peak"\n'))
    assert peak.band_hz is None
    refused(PRESET + '[acquisition]\ndwell_converged_on = "peak"\n',
            "acquisition.dwell_converged_on", 'only read with dwell = "adaptive"')
