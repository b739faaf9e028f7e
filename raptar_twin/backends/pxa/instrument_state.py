"""The settings state of the virtual PXA, at its X-series preset values (``*RST``)."""

from __future__ import annotations

from dataclasses import dataclass


@dataclass
class InstrumentState:
    """Mutable on purpose: the SCPI setting commands write it one field at a time."""

    center_hz: float = 13.255e9  # X-series preset values
    span_hz: float = 26.49e9
    rbw_hz: float = 3e6
    vbw_hz: float = 3e6
    detector: str = "NORM"
    trace_type: str = "WRIT"
    sweep_points: int = 1001
    reference_level_dbm: float = 0.0
    data_format: str = "ASC"
    byte_order: str = "NORM"
    input_port: str = "RF"
    mixer_band: str = "V"
    hold_count: int = 100
    continuous: bool = True
