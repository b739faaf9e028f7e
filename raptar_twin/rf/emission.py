"""What the DUT transmits over time: a CW tone, or an FMCW radar's chirps in frames.

The link budget (``rf.link_budget``) gives the power that reaches the probe; the emission gives
that power its time-frequency structure, which is what a swept analyzer's trace is made of.

FMCW timeline (sawtooth up-chirps, transmitter on only during a ramp): frames start every
``frame_period_s``; a frame holds ``chirps_per_frame`` chirps, one every
``chirp_repetition_s``; each chirp sweeps linearly from ``start_hz`` to ``stop_hz`` in
``chirp_duration_s``, then the transmitter is off until the next chirp. The idle gap between
frames is ``frame_period_s - chirps_per_frame * chirp_repetition_s``.
"""

from __future__ import annotations

from dataclasses import dataclass

EMISSION_KINDS = ("cw", "fmcw")


@dataclass(frozen=True)
class Emission:
    """The DUT's emission (``[rig.dut.emission]``); ``kind = "cw"`` ignores every other field
    (the tone sits at ``[rf] freq_hz``). ``tx_power_dbm`` None: the ``[rf]`` transmit power."""

    kind: str = "cw"
    start_hz: float = 0.0
    stop_hz: float = 0.0
    chirp_duration_s: float = 0.0
    chirp_repetition_s: float = 0.0
    chirps_per_frame: int = 1
    frame_period_s: float = 0.0
    tx_power_dbm: float | None = None

    @property
    def fmcw(self) -> bool:
        return self.kind == "fmcw"

    @property
    def bandwidth_hz(self) -> float:
        return self.stop_hz - self.start_hz

    @property
    def chirp_rate_hz_per_s(self) -> float:
        return self.bandwidth_hz / self.chirp_duration_s

    @property
    def duty_cycle(self) -> float:
        """The fraction of time the transmitter is on (1 for a CW tone)."""
        if not self.fmcw:
            return 1.0
        return self.chirps_per_frame * self.chirp_duration_s / self.frame_period_s

    @property
    def frame_gap_s(self) -> float:
        """Idle time between the last chirp slot of a frame and the next frame."""
        return self.frame_period_s - self.chirps_per_frame * self.chirp_repetition_s


#: Infineon XENSIV BGT60TR13C with the register set of Infineon's own PSoC 6 gesture example
#: (github.com/Infineon/mtb-example-psoc6-radar-gestures, source/radar_settings.h): 58.5-62.5
#: GHz, 64 samples per chirp at 2 MS/s (a 32 us sampled ramp), 32 chirps per frame every
#: 299.787 us, one frame every 30.0446 ms. The transmit power is the [rf] table's.
BGT60TR13C = Emission(kind="fmcw", start_hz=58.5e9, stop_hz=62.5e9, chirp_duration_s=32e-6,
                      chirp_repetition_s=299.787e-6, chirps_per_frame=32,
                      frame_period_s=30.0446e-3)
EMISSION_PRESETS: dict[str, Emission] = {"bgt60tr13c": BGT60TR13C}
