"""The adaptive dwell's scenario fields and journal member; the sampling-adequacy rule."""

from __future__ import annotations

import math

import pytest

from raptar_twin.campaign.controller import converged_dwell
from raptar_twin.errors import ScenarioError
from raptar_twin.records import PointRecord
from raptar_twin.scenario.sampling import (
    EXTRA_MODES,
    dut_board_min_sphere_radius_m,
    sampling_adequacy,
)
from raptar_twin.scenario.acquisition_spec import AcquisitionSpec
from raptar_twin.scenario.loader import load_scenario
from raptar_twin.scenario.spec import parse_scenario

BASE = """
name = "dwell"
[grid]
[[grid.shells]]
radius_m = 0.05
dphi_deg = 10
theta_deg = [10, 20]
"""

# Written by the journal writer before dwell_increments_db existed (table4_5cm_10deg, seed 0).
PRE_EXISTING_LINE = (
    '{"index":0,"phi_deg":0.0,"theta_deg":10.0,"radius_m":0.05,"status":"measured",'
    '"power_dbm":-25.3942762,"reason":null,"valid":true,"lab_time_s":32.126,'
    '"wall_time_utc":"2026-12-17T16:35:56.366+00:00","motion_s":11.946,'
    '"settle_s":0.17999999999999972,"dwell_s":20.0,"acquire_s":0.0,'
    '"planning_ms":14.067639000131749,"planner":"RRTConnect","path_length_rad":2.2396785428397625,'
    '"home_fallback":false,"q_rad":[0.41396881672554137,-0.03618200405232315,'
    '0.041723874654656996,-2.364391102086445,0.09439405778789509,2.169219636262713,'
    '2.1415044537012937],"probe_position_true_m":[0.44726677659265546,0.17199521036961568,'
    '0.27493895235499627],"noise_floor_dbm":-60.26384092,"sha256":"309e96129aa06e30"}')


def _acq(lines: str):
    return parse_scenario(BASE + "[acquisition]\n" + lines, "d.toml").acquisition


def test_fixed_dwell_stays_the_default():
    acq = parse_scenario(BASE, "d.toml").acquisition
    assert acq == AcquisitionSpec() and acq.dwell == "fixed" and not acq.adaptive
    assert acq.dwell_s == 20.0


def test_adaptive_fields_load_into_the_driver_rule():
    acq = _acq('dwell = "adaptive"\ndwell_min_s = 0.5\ndwell_max_s = 8\ndwell_tolerance_db = 0.02\n'
               "dwell_stable_reads = 4\ndwell_poll_s = 0.1\n")
    assert acq.adaptive
    s = parse_scenario(BASE + "[acquisition]\n" + 'dwell = "adaptive"\ndwell_max_s = 8\n', "d.toml")
    rule = converged_dwell(s)
    assert (rule.min_s, rule.max_s, rule.tolerance_db, rule.stable_reads, rule.poll_s) == \
        (1.0, 8.0, 0.05, 3, 0.25)
    assert (acq.dwell_min_s, acq.dwell_max_s, acq.dwell_stable_reads) == (0.5, 8.0, 4)


@pytest.mark.parametrize("lines, field, problem", [
    ('dwell = "smart"\n', "acquisition.dwell", "adaptive, fixed"),
    ("dwell_min_s = 2\n", "acquisition.dwell_min_s", 'only read with dwell = "adaptive"'),
    ('dwell = "adaptive"\ndwell_s = 5\n', "acquisition.dwell_s", "not read with"),
    ('dwell = "adaptive"\ndwell_min_s = 5\ndwell_max_s = 2\n', "acquisition.dwell_max_s",
     "must not be below acquisition.dwell_min_s"),
    ('dwell = "adaptive"\ndwell_stable_reads = 0\n', "acquisition.dwell_stable_reads", ">= 1"),
    ('dwell = "adaptive"\ndwell_tolerance_db = 0\n', "acquisition.dwell_tolerance_db", "> 0"),
    ('dwell = "adaptive"\ndwell_poll_s = 0.001\n', "acquisition.dwell_poll_s", ">= 0.01"),
])
def test_bad_dwell_fields_fail_in_one_line_naming_the_field(lines, field, problem):
    with pytest.raises(ScenarioError) as err:
        _acq(lines)
    assert err.value.field == field and problem in str(err.value)
    assert "\n" not in str(err.value)


def test_a_record_without_increments_serializes_as_before():
    old = PointRecord.from_json(PRE_EXISTING_LINE, require_checksum=True)
    assert old.dwell_increments_db is None
    assert old.to_json() == PRE_EXISTING_LINE  # same bytes, same checksum
    assert "dwell_increments_db" not in old.to_dict()


def test_increments_round_trip_and_are_covered_by_the_checksum():
    rec = PointRecord(index=3, phi_deg=0.0, theta_deg=10.0, radius_m=0.05, status="measured",
                      power_dbm=-30.0, valid=True, dwell_s=1.25,
                      dwell_increments_db=(0.01, 0.0, 0.002))
    line = rec.to_json()
    assert '"dwell_increments_db":[0.01,0.0,0.002]' in line
    assert PointRecord.from_json(line, require_checksum=True) == rec
    with pytest.raises(ScenarioError) as err:
        PointRecord.from_json(line.replace("[0.01,", "[0.0,"), require_checksum=True)
    assert err.value.field == "sha256"
    for bad in ("0.1", [float("nan")], ["x"]):
        with pytest.raises(ValueError, match="dwell_increments_db"):
            PointRecord(index=0, phi_deg=0.0, theta_deg=0.0, radius_m=0.05, status="measured",
                        power_dbm=-30.0, valid=True, dwell_increments_db=bad)


def test_sampling_rule_on_the_shipped_grid():
    s = load_scenario("table4_5cm_10deg")
    a = sampling_adequacy(s)
    r0 = dut_board_min_sphere_radius_m(s)
    assert a.min_sphere_radius_m == r0 and a.min_sphere_from == "DUT board"
    # board corner: (2.88 + 20, 2.57 + 17.5, 2.5) mm from the scan centre
    assert r0 == pytest.approx(math.sqrt(22.88**2 + 20.07**2 + 2.5**2) * 1e-3)
    k = 2 * math.pi * s.rf.freq_hz / 299_792_458.0
    assert a.modes == math.ceil(k * r0) + EXTRA_MODES
    assert a.max_step_deg == pytest.approx(180.0 / a.modes)
    assert not a.resolves and "10 deg" in a.reason  # 10 deg steps alias a 30 mm board at 60 GHz
    e_lin = 10 ** (0.1 / 20) - 1
    assert a.radial_tolerance_m == pytest.approx(0.05 * e_lin)  # 0.58 mm for 0.1 dB at 5 cm
    assert a.tangential_tolerance_m == pytest.approx(0.05 * e_lin / a.modes)


def test_a_small_radiator_on_a_fine_grid_is_resolved():
    text = BASE.replace("dphi_deg = 10", "dphi_deg = 5").replace("[10, 20]", "[10, 15, 20]")
    s = parse_scenario(text + "[sampling]\nmin_sphere_radius_m = 0.005\namplitude_error_db = 0.5\n",
                       "d.toml")
    a = sampling_adequacy(s)
    assert a.min_sphere_from == "scenario" and a.modes == math.ceil(2 * math.pi / s.rf.wavelength_m
                                                                    * 0.005) + EXTRA_MODES
    assert a.resolves and a.max_step_deg > 5.0
    inside = parse_scenario(text + "[sampling]\nmin_sphere_radius_m = 0.06\n", "d.toml")
    assert not sampling_adequacy(inside).resolves
    assert "inside the minimum sphere" in sampling_adequacy(inside).reason
    with pytest.raises(ScenarioError) as err:
        parse_scenario(text + "[sampling]\nradius_m = 0.01\n", "d.toml")
    assert err.value.field == "sampling.radius_m" and "amplitude_error_db" in str(err.value)


def test_dwell_study_variants_change_only_the_dwell():
    from raptar_twin.studies.dwell import dwell_variant, setting_label

    base = load_scenario("table4_8cm_20deg")
    fixed = dwell_variant(base, 2.0)
    assert fixed.acquisition == AcquisitionSpec(dwell_s=2.0)
    assert (fixed.grid, fixed.rig, fixed.rf) == (base.grid, base.rig, base.rf)
    adaptive = dwell_variant(base, None)
    assert adaptive.acquisition.adaptive and adaptive.acquisition.dwell_min_s == 1.0
    floor = dwell_variant(adaptive, None, 25.0)  # a floor above the ceiling lifts the ceiling
    assert (floor.acquisition.dwell_min_s, floor.acquisition.dwell_max_s) == (25.0, 25.0)
    assert dwell_variant(floor, 5.0).acquisition == AcquisitionSpec(dwell_s=5.0)
    assert [setting_label(20.0), setting_label(None), setting_label(None, 3.0)] == \
        ["fixed 20 s", "adaptive", "adaptive, min 3 s"]


def test_the_minimum_sphere_follows_a_dut_body_from_the_scenario():
    # A 60 x 40 x 20 mm module centred 5 mm below the antenna reference point: the farthest
    # corner is (30, 20, 15) mm from it.
    text = BASE + ("[rig.dut]\nshape = \"box\"\nsize_m = [0.06, 0.04, 0.02]\n"
                   "center_m = [0.44, 0.17, 0.06]\nantenna_m = [0.0, 0.0, 0.005]\n")
    s = parse_scenario(text, "module.toml")
    a = sampling_adequacy(s)
    assert a.min_sphere_from == "DUT body"
    assert a.min_sphere_radius_m == pytest.approx(math.sqrt(30**2 + 20**2 + 15**2) * 1e-3)
