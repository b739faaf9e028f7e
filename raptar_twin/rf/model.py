"""The rig's RF model from its configuration: built-in or file patterns, reflectors, near field,
installation scatterers."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

from raptar_twin.rf.config import RfConfig
from raptar_twin.rf.installation import installation_sources
from raptar_twin.rf.link_budget import RfModel
from raptar_twin.rf.multipath import TABLE_TOP_Z_M, rig_reflectors
from raptar_twin.rf.near_field import ApertureProbe
from raptar_twin.rf.patterns import DutPattern, HornPattern


def check_pattern_files(config: RfConfig, base_dir: str | Path | None = None) -> None:
    """Read every pattern file ``config`` names (relative to ``base_dir``) as a run reads them,
    so ``validate`` and ``plan`` refuse what ``run`` would (a ScenarioError naming the file);
    a configuration without pattern files reads nothing and imports nothing."""
    if config.dut_pattern_file or config.probe_pattern_file:
        build_rf_model(config, base_dir=base_dir)


def build_rf_model(config: RfConfig | None = None, table_top_z_m: float = TABLE_TOP_Z_M,
                   base_dir: str | Path | None = None, plates: Sequence = ()) -> RfModel:
    """RfModel of the rig: built-in or file patterns (relative to ``base_dir``) + rig reflectors;
    ``plates``: the scenario objects' RF roles (``rf.objects``), part of multipath."""
    from raptar_twin.rf.pattern_io import load_pattern

    config = config or RfConfig()

    def resolve(name: str) -> Path:
        p = Path(name)
        return p if p.is_absolute() or base_dir is None else Path(base_dir) / p

    dut = (load_pattern(resolve(config.dut_pattern_file), freq_hz=config.freq_hz)
           if config.dut_pattern_file else DutPattern.from_config(config))
    probe = (load_pattern(resolve(config.probe_pattern_file), freq_hz=config.freq_hz)
             if config.probe_pattern_file else HornPattern.from_config(config))
    aperture = None
    if config.near_field_enabled:
        if config.probe_pattern_file:
            raise ValueError("near_field_enabled needs the built-in aperture probe; "
                             "probe_pattern_file only describes a far-field pattern")
        aperture = ApertureProbe.from_config(config)
    objects = tuple(plates) if config.multipath_enabled else ()
    return RfModel(config, dut, probe, rig_reflectors(config, table_top_z_m), aperture=aperture,
                   secondary_sources=installation_sources(config) + objects)
