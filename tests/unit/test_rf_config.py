"""RfConfig: TOML-settable plain fields with units in their names, validation, clocks."""

from __future__ import annotations

import dataclasses
import threading

import pytest

from raptar_twin.backends.clock import SimClock, WallClock
from raptar_twin.backends.protocols import Clock
from raptar_twin.errors import ScenarioError
from raptar_twin.rf import RfConfig, rf_config_from_mapping

UNIT_SUFFIXES = ("_hz", "_dbm", "_dbi", "_db", "_deg", "_m", "_s", "_dbm_per_hz", "_coefficient",
                 "_enabled", "_file")


def test_every_field_is_plain_and_names_its_unit():
    for f in dataclasses.fields(RfConfig):
        value = getattr(RfConfig(), f.name)
        assert type(value) in (float, bool, str), f.name
        assert f.name.endswith(UNIT_SUFFIXES), f.name


def test_defaults_and_physical_validation():
    cfg = RfConfig()
    assert 58e9 <= cfg.freq_hz <= 63e9
    assert cfg.cross_pol_floor_db <= -30.0
    assert cfg.wavelength_m == pytest.approx(4.955e-3, rel=1e-3)
    with pytest.raises(ValueError, match="table_reflection_coefficient"):
        RfConfig(table_reflection_coefficient=-1.5)
    with pytest.raises(ValueError, match="cross_pol_floor_db"):
        RfConfig(cross_pol_floor_db=3.0)


def test_from_mapping_names_the_field():
    cfg = rf_config_from_mapping({"tx_power_dbm": 3, "noise_enabled": False}, "s.toml")
    assert cfg.tx_power_dbm == 3.0 and isinstance(cfg.tx_power_dbm, float) and cfg.noise_enabled is False
    with pytest.raises(ScenarioError, match=r"s.toml: rf.tx_power: unknown RF parameter") as info:
        rf_config_from_mapping({"tx_power": 3.0}, "s.toml")
    assert "tx_power_dbm" in str(info.value)  # lists the valid choices
    with pytest.raises(ScenarioError, match="rf.noise_enabled"):
        rf_config_from_mapping({"noise_enabled": 1}, "s.toml")
    with pytest.raises(ScenarioError, match="freq_hz must be > 0"):
        rf_config_from_mapping({"freq_hz": -1.0}, "s.toml")


def test_sim_clock_advances_only_on_sleep_and_is_thread_safe():
    clock = SimClock()
    assert isinstance(clock, Clock) and isinstance(WallClock(), Clock)
    assert clock.now_s() == 0.0
    threads = [threading.Thread(target=lambda: [clock.sleep(0.5) for _ in range(1000)]) for _ in range(4)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert clock.now_s() == 2000.0
    with pytest.raises(ValueError):
        clock.sleep(-1.0)


def test_wall_clock_is_monotonic_from_zero():
    clock = WallClock()
    a = clock.now_s()
    clock.sleep(0.001)
    assert 0.0 <= a < clock.now_s()
