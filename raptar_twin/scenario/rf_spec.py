"""The ``[rf]`` section: the RF model's configuration, read by the one table validator into
:class:`~raptar_twin.rf.config.RfConfig`; a declared ``[probe]`` sets the horn it models."""

from __future__ import annotations

from raptar_twin.rf.config import RfConfig, rf_config_from_mapping, rf_config_from_table
from raptar_twin.scenario.probe_spec import ProbeSpec, flare_slant_lengths_m
from raptar_twin.toml_table import Table


def read_rf(t: Table, probe: ProbeSpec | None = None) -> RfConfig:
    """The typed RF model configuration: names and types through the table validator, the
    physics by RfConfig. A declared ``[probe]`` sets the horn aperture the RF model uses (and
    ``[rf]`` may not)."""
    if probe is None:
        return rf_config_from_table(t)
    for key in ("horn_aperture_e_m", "horn_aperture_h_m"):
        if key in t.data:
            raise t.error(key, "this scenario has a [probe] table: the horn aperture is set "
                          "there (aperture_e_m, aperture_h_m)")
    flare_e_m, flare_h_m = flare_slant_lengths_m(probe)
    values = {"horn_aperture_e_m": probe.aperture_e_m, "horn_aperture_h_m": probe.aperture_h_m,
              "horn_flare_e_m": flare_e_m, "horn_flare_h_m": flare_h_m, **t.data}
    return rf_config_from_mapping(values, t.file, t.path)
