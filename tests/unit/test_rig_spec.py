"""[rig.dut], [[rig.objects]] and [probe] parsing: each bad input is one ScenarioError naming
the field and the problem; the lab's defaults stay what they were."""

from __future__ import annotations

import math

import pytest

from raptar_twin.errors import ScenarioError
from raptar_twin.rf.config import RfConfig
from raptar_twin.scenario.probe_spec import PROBE_PRESETS, ProbeSpec
from raptar_twin.scenario.rig_spec import DutSpec, dut_clearance_radius_m
from raptar_twin.scenario.spec import parse_scenario

GRID = '''name = "own_cell"
[grid]
[[grid.shells]]
radius_m = 0.08
dphi_deg = 90
theta_deg = [0, 30]
'''
BOX = '''[[rig.objects]]
name = "tray"
shape = "box"
size_m = [0.1, 0.05, 0.02]
position_m = [0.6, 0.0, 0.1]
'''


def parse(extra: str = ""):
    return parse_scenario(GRID + extra, "own.toml")


def refused(extra: str, field: str, problem: str) -> None:
    with pytest.raises(ScenarioError) as info:
        parse(extra)
    assert info.value.field == field, str(info.value)
    assert problem in str(info.value), str(info.value)


def test_defaults_are_the_lab_cell():
    s = parse()
    assert s.rig.dut == DutSpec() and s.rig.objects == () and s.probe == ProbeSpec()
    assert s.rf == RfConfig() and s.probe.mixer_band == "V"
    assert dut_clearance_radius_m(s.rig) == 0.0  # the lab's DUT lies below its antenna


def test_objects_parse_with_their_defaults():
    obj = parse("[rig]\n" + BOX.replace("[[rig.objects]]", "[[rig.objects]]", 1)).rig.objects[0]
    assert (obj.name, obj.shape, obj.size_m, obj.frame, obj.rf_role) == \
        ("tray", "box", (0.1, 0.05, 0.02), "base", "none")
    assert obj.geom_name == "objects/tray" and not obj.as_built_only
    absorber = parse(BOX + 'rf_role = "absorber"\n').rig.objects[0]
    assert absorber.reflection_coefficient == -0.05


@pytest.mark.parametrize("extra, field, problem", [
    (BOX + BOX, "rig.objects[1].name", "a second object named 'tray'"),
    (BOX.replace('"box"', '"cone"'), "rig.objects[0].shape", "box, cylinder, mesh, sphere"),
    (BOX + "radius_m = 0.1\n", "rig.objects[0].radius_m", "unknown field"),
    (BOX + 'rf_role = "reflector"\n', "rig.objects[0].reflection_coefficient",
     "missing required field"),
    (BOX + "reflection_coefficient = -0.5\n", "rig.objects[0].reflection_coefficient",
     'rf_role "none"'),
    (BOX.replace('"tray"', '"a/b"'), "rig.objects[0].name", "not a usable object name"),
    ("[rig]\nriser = true\n[rig.dut]\nmount = \"riser\"\n", "rig.riser", "[rig.dut]"),
    ("[rig.dut]\nmount = \"object\"\nobject = \"post\"\n", "rig.dut.object", "(none)"),
    ("[rig.dut]\nsize_m = [0.04, 0.04, 0.1]\nantenna_m = [0, 0, -0.03]\n",
     "grid.shells[0].radius_m", "inside the DUT body"),
    ('[probe]\nband = "WR-8"\n', "probe.band", "WR-10, WR-12, WR-15"),
    ('[probe]\nthroat_m = 0.05\n', "probe.throat_m", "a horn flares out"),
    ('[probe]\n[rf]\nhorn_aperture_e_m = 0.02\n', "rf.horn_aperture_e_m", "set there"),
    ('[probe]\nband = "WR-12"\n[acquisition]\ncenter_freq_hz = 55e9\n',
     "acquisition.center_freq_hz", "55 GHz is outside the WR-12 probe's waveguide band 60-90 GHz"),
    ('[probe]\nmixer_band = "W"\n', "acquisition.center_freq_hz",
     "60.5 GHz is outside the W-band mixer's band 75-110 GHz"),
    ('[probe]\nband = "WR-10"\n[acquisition]\ncenter_freq_hz = 94e9\n', "rf.freq_hz",
     "60.5 GHz is outside the WR-10 probe's waveguide band 75-110 GHz; set [probe] band = one "
     "of WR-15, WR-12"),
])
def test_bad_cells_are_refused_naming_the_field(extra, field, problem):
    refused(extra, field, problem)


def test_a_probe_preset_sets_the_horn_and_the_rf_aperture():
    s = parse('[probe]\nband = "WR-10"\n[acquisition]\ncenter_freq_hz = 94e9\n'
              "[rf]\nfreq_hz = 94e9\n")
    assert s.probe == PROBE_PRESETS["WR-10"]
    assert (s.rf.horn_aperture_e_m, s.rf.horn_aperture_h_m) == (0.020, 0.026)
    own = parse('[probe]\naperture_e_m = 0.025\naperture_h_m = 0.035\n')
    assert (own.rf.horn_aperture_e_m, own.rf.horn_aperture_h_m) == (0.025, 0.035)


def test_a_declared_probe_sets_the_horns_flare_phase_error():
    base = 'name = "p"\n[[grid.shells]]\nradius_m = 0.08\ndphi_deg = 90\ntheta_deg = [0]\n'
    s = parse_scenario(base + "[probe]\nband = \"WR-15\"\n", "p.toml")
    # 30 mm aperture flaring from a 19 mm throat over 40 mm: apex 109.1 mm behind the aperture
    apex_m = 0.040 * 0.030 / (0.030 - 0.019)
    assert s.rf.horn_flare_e_m == pytest.approx(math.hypot(apex_m, 0.015))
    assert s.rf.horn_flare_h_m == pytest.approx(math.hypot(0.040 * 0.040 / 0.021, 0.020))
    untouched = parse_scenario(base, "p.toml")  # the lab probe without [probe]: as before
    assert untouched.rf.horn_flare_e_m == 0.0 == untouched.rf.horn_flare_h_m
    given = parse_scenario(base + "[probe]\nband = \"WR-15\"\n[rf]\nhorn_flare_e_m = 0.2\n",
                           "p.toml")
    assert given.rf.horn_flare_e_m == 0.2
    no_flare = parse_scenario(base + "[probe]\nthroat_m = 0.030\n", "p.toml")
    assert no_flare.rf.horn_flare_e_m == 0.0 and no_flare.rf.horn_flare_h_m > 0.0
