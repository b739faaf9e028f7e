"""The ``[probe]`` section: the horn, its waveguide band and external mixer, the bracket that
carries them; the shipped presets by waveguide, and the check that the tone lies in the bands."""

from __future__ import annotations

import math
from dataclasses import dataclass

from raptar_twin.analyzer_limits import MIXER_BANDS_HZ
from raptar_twin.errors import ScenarioError
from raptar_twin.rf.config import RfConfig
from raptar_twin.scenario.acquisition_spec import AcquisitionSpec
from raptar_twin.toml_table import Table


@dataclass(frozen=True)
class ProbeSpec:
    """The probe (``[probe]``): a pyramidal horn on a rectangular waveguide and its external
    harmonic mixer.

    Horn: aperture ``aperture_e_m`` (along the E-field, probe x) by ``aperture_h_m`` (H-plane,
    probe y), flaring back over ``length_m`` to a square ``throat_m`` (the waveguide flange);
    the aperture centre is the probe frame. ``band_hz``: the waveguide's operating band;
    ``mixer_band``: the PXA external-mixer band (analyzer_limits.MIXER_BANDS_HZ). The mixer body is
    a box of ``mixer_size_m`` (full extents) at ``mixer_position_m`` in the flange frame, yawed
    like the bracket arm it sits on. The L-shaped bracket is two boxes in the flange frame, both
    yawed -45 deg: a plate (``bracket_plate_*``) on the flange and an arm (``bracket_arm_*``) that
    carries horn and mixer; sizes are full extents. (Where the horn aperture sits relative to the
    flange is the rig's ``bracket_euler_deg`` / ``bracket_translation_m``.)
    """

    band: str = "WR-15"
    band_hz: tuple[float, float] = (50e9, 75e9)
    mixer_band: str = "V"
    aperture_e_m: float = 0.030
    aperture_h_m: float = 0.040
    length_m: float = 0.040
    throat_m: float = 0.019
    mixer_size_m: tuple[float, float, float] = (0.03, 0.02, 0.025)
    mixer_position_m: tuple[float, float, float] = (0.067, -0.067, 0.0225)
    bracket_plate_size_m: tuple[float, float, float] = (0.078, 0.05, 0.01)
    bracket_plate_position_m: tuple[float, float, float] = (0.0045, -0.0045, 0.005)
    bracket_arm_size_m: tuple[float, float, float] = (0.08, 0.065, 0.1)
    bracket_arm_position_m: tuple[float, float, float] = (0.06, -0.06, -0.04)


#: Shipped horn + mixer presets by waveguide: the lab's Quinstar WR-15 / M1971V (V band), and
#: E- and W-band standard-gain horns (~25 dBi at mid band) with the M1971E / M1971W mixers.
PROBE_PRESETS: dict[str, ProbeSpec] = {
    "WR-15": ProbeSpec(),
    "WR-12": ProbeSpec("WR-12", (60e9, 90e9), "E", 0.024, 0.032, 0.036, 0.015),
    "WR-10": ProbeSpec("WR-10", (75e9, 110e9), "W", 0.020, 0.026, 0.030, 0.013),
}


def flare_slant_lengths_m(probe: ProbeSpec) -> tuple[float, float]:
    """(E-plane, H-plane) slant lengths from the aperture edge to the flare's virtual apex of a
    pyramidal horn flaring from the square throat to the aperture over ``length_m``: they set
    the horn's quadratic aperture phase error in the near-field model."""
    def slant(aperture_m: float) -> float:
        if aperture_m <= probe.throat_m:  # no flare in this plane: no phase error (0)
            return 0.0
        apex_m = probe.length_m * aperture_m / (aperture_m - probe.throat_m)
        return math.hypot(apex_m, aperture_m / 2.0)

    return slant(probe.aperture_e_m), slant(probe.aperture_h_m)


def read_probe(t: Table) -> ProbeSpec:
    band = t.string("band", ProbeSpec().band, choices=tuple(PROBE_PRESETS))
    p = PROBE_PRESETS[band]
    spec = ProbeSpec(
        band=band,
        band_hz=p.band_hz,
        mixer_band=t.string("mixer_band", p.mixer_band, choices=tuple(MIXER_BANDS_HZ)),
        aperture_e_m=t.number("aperture_e_m", p.aperture_e_m, gt=0.0, le=0.3),
        aperture_h_m=t.number("aperture_h_m", p.aperture_h_m, gt=0.0, le=0.3),
        length_m=t.number("length_m", p.length_m, gt=0.0, le=0.3),
        throat_m=t.number("throat_m", p.throat_m, gt=0.0, le=0.1),
        mixer_size_m=t.numbers("mixer_size_m", p.mixer_size_m, length=3, gt=0.0, le=0.3),
        mixer_position_m=t.numbers("mixer_position_m", p.mixer_position_m, length=3,
                                   ge=-0.3, le=0.3),
        bracket_plate_size_m=t.numbers("bracket_plate_size_m", p.bracket_plate_size_m,
                                       length=3, gt=0.0, le=0.3),
        bracket_plate_position_m=t.numbers("bracket_plate_position_m",
                                           p.bracket_plate_position_m, length=3, ge=-0.3, le=0.3),
        bracket_arm_size_m=t.numbers("bracket_arm_size_m", p.bracket_arm_size_m, length=3,
                                     gt=0.0, le=0.3),
        bracket_arm_position_m=t.numbers("bracket_arm_position_m", p.bracket_arm_position_m,
                                         length=3, ge=-0.3, le=0.3),
    )
    if spec.throat_m > min(spec.aperture_e_m, spec.aperture_h_m):
        raise t.error("throat_m", f"{spec.throat_m} m is wider than the aperture "
                      f"({spec.aperture_e_m} x {spec.aperture_h_m} m); a horn flares out")
    t.finish()
    return spec


def check_band(source: str, probe: ProbeSpec, acquisition: AcquisitionSpec,
                rf: RfConfig) -> None:
    """The DUT's tone and the analyzer's centre lie in the probe's waveguide band and its mixer's
    band; else one line naming the field, the bands and the presets that would cover it."""
    mixer_hz = MIXER_BANDS_HZ[probe.mixer_band]
    for field_name, freq in (("acquisition.center_freq_hz", acquisition.center_freq_hz),
                             ("rf.freq_hz", rf.freq_hz)):
        for what, (lo, hi) in ((f"the {probe.band} probe's waveguide band", probe.band_hz),
                               (f"the {probe.mixer_band}-band mixer's band", mixer_hz)):
            if not lo <= freq <= hi:
                fits = [n for n, pr in PROBE_PRESETS.items()
                        if pr.band_hz[0] <= freq <= pr.band_hz[1]]
                hint = (f"set [probe] band = one of {', '.join(fits)}" if fits
                        else "no shipped probe preset covers it")
                raise ScenarioError(source, field_name,
                                    f"{freq / 1e9:g} GHz is outside {what} {lo / 1e9:g}-"
                                    f"{hi / 1e9:g} GHz; {hint}")
