"""The ``[sampling]`` section: what the angular grid must resolve (the DUT's minimum sphere and
the amplitude error the probe position may cause)."""

from __future__ import annotations

from dataclasses import dataclass

from raptar_twin.toml_table import Table


@dataclass(frozen=True)
class SamplingSpec:
    """What the angular grid must resolve (``[sampling]``): the DUT's minimum-sphere radius (the
    smallest sphere about the scan centre enclosing what radiates; None: the DUT board of the
    fixture, see ``scenario.sampling``) and the amplitude error the probe position may cause."""

    min_sphere_radius_m: float | None = None
    amplitude_error_db: float = 0.1


def read_sampling(t: Table) -> SamplingSpec:
    d = SamplingSpec()
    return t.finished(SamplingSpec(
        min_sphere_radius_m=t.number("min_sphere_radius_m", d.min_sphere_radius_m, gt=0.0, le=1.0),
        amplitude_error_db=t.number("amplitude_error_db", d.amplitude_error_db, gt=0.0, le=10.0),
    ))
