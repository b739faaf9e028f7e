"""Markers 1..12 of the virtual PXA, on trace 1; Y reads the live trace at the marker's point.

Peak search (highest point), next peak (the highest peak below the marker that falls by the 6 dB
peak excursion on both sides, else +202 "No peak found"), X set (snapped to the nearest trace
point) and query, state and mode (normal or off).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from raptar_twin.backends.pxa.scpi_syntax import (
    ScpiError,
    bool_arg,
    enum_arg,
    format_nr3,
    parse_number_arg,
)
from raptar_twin.backends.pxa.status_model import StatusModel
from raptar_twin.backends.pxa.sweep import Sweeper

MARKERS = 12
PEAK_EXCURSION_DB = 6.0  # X-series preset peak excursion, the criterion of next-peak searches
SCPI_NAN_REPLY = "+9.91000000000000E+037"  # what an off marker's X/Y answers


def find_peaks(trace_db: np.ndarray, excursion_db: float = PEAK_EXCURSION_DB) -> np.ndarray:
    """Indices of the peaks of a trace: local maxima that fall by at least ``excursion_db`` on
    both sides before the trace rises above them again (a trace edge is no fall)."""
    t = np.asarray(trace_db, dtype=float)
    if t.size < 3:
        return np.zeros(0, dtype=int)
    candidates = np.flatnonzero((t[1:-1] > t[:-2]) & (t[1:-1] >= t[2:])) + 1

    def falls(i: int, step: int) -> bool:
        j = i + step
        while 0 <= j < t.size:
            if t[j] > t[i]:
                return False
            if t[i] - t[j] >= excursion_db:
                return True
            j += step
        return False

    return np.array([i for i in candidates if falls(i, -1) and falls(i, 1)], dtype=int)


@dataclass
class Marker:
    mode: str = "OFF"  # "POS" (normal) or "OFF"
    x_hz: float = 0.0
    trace: int = 1


_MARKER_MODE = enum_arg(("POSition", "OFF"))  # DELTa and FIXed are not modeled


class Markers:
    """The marker set; handlers take ``(n, arg, query)`` with ``n`` the marker number."""

    def __init__(self, sweeper: Sweeper, status: StatusModel) -> None:
        self._sweeper, self._status = sweeper, status
        self.preset()

    def preset(self) -> None:
        self._markers = [Marker() for _ in range(MARKERS)]

    def _point_of(self, marker: Marker) -> int:
        return int(np.argmin(np.abs(self._sweeper.frequencies_hz() - marker.x_hz)))

    def _place(self, marker: Marker, index: int) -> None:
        marker.mode = "POS"
        marker.x_hz = float(self._sweeper.frequencies_hz()[index])

    def _turn_on(self, marker: Marker) -> None:
        """An off marker turned on appears at the center of the screen."""
        if marker.mode == "OFF":
            self._place(marker, self._sweeper.state.sweep_points // 2)

    def _switch(self, marker: Marker, on: bool) -> None:
        if on:
            self._turn_on(marker)
        else:
            marker.mode = "OFF"

    def _trace_db(self) -> np.ndarray:
        self._sweeper.materialize()
        return 10.0 * np.log10(self._sweeper.trace_mw)

    # --- command handlers ----------------------------------------------------------------------
    def peak_search(self, n: int, arg: str, query: bool) -> None:
        self._sweeper.materialize()
        self._place(self._markers[n - 1], int(np.argmax(self._sweeper.trace_mw)))

    def next_peak(self, n: int, arg: str, query: bool) -> None:
        marker = self._markers[n - 1]
        if marker.mode == "OFF":  # X-series: an off marker is turned on by a peak search
            return self.peak_search(n, arg, query)
        trace_db = self._trace_db()
        here_db = trace_db[self._point_of(marker)]
        lower = [i for i in find_peaks(trace_db) if trace_db[i] < here_db]
        if not lower:
            raise ScpiError(202, "No peak found")  # the marker stays where it is
        self._place(marker, max(lower, key=lambda i: trace_db[i]))
        return None

    def x(self, n: int, arg: str, query: bool) -> str | None:
        marker = self._markers[n - 1]
        if query:
            return format_nr3(marker.x_hz) if marker.mode != "OFF" else SCPI_NAN_REPLY
        x_hz = parse_number_arg(arg)
        freqs = self._sweeper.frequencies_hz()
        if not freqs[0] <= x_hz <= freqs[-1]:
            self._status.push_error(-222, "Data out of range")
        self._place(marker, int(np.argmin(np.abs(freqs - x_hz))))
        return None

    def y(self, n: int, arg: str, query: bool) -> str:
        marker = self._markers[n - 1]
        if marker.mode == "OFF":
            return SCPI_NAN_REPLY
        self._sweeper.materialize()
        return format_nr3(float(10.0 * np.log10(self._sweeper.trace_mw[self._point_of(marker)])))

    def marker_state(self, n: int, arg: str, query: bool) -> str | None:
        marker = self._markers[n - 1]
        if query:
            return "0" if marker.mode == "OFF" else "1"
        self._switch(marker, bool_arg(arg))
        return None

    def mode(self, n: int, arg: str, query: bool) -> str | None:
        marker = self._markers[n - 1]
        if query:
            return marker.mode
        self._switch(marker, _MARKER_MODE(arg) == "POS")
        return None

    def trace(self, n: int, arg: str, query: bool) -> str | None:
        marker = self._markers[n - 1]
        if query:
            return str(marker.trace)
        if parse_number_arg(arg) != 1:
            raise ScpiError(-224, "Illegal parameter value;only TRACE1 is modeled")
        return None

    def all_off(self, arg: str, query: bool) -> None:
        for marker in self._markers:
            marker.mode = "OFF"
