"""Spectrum-analyzer value types and validators shared by the PXA driver and the virtual PXA.

Importable without pyvisa: the scenario layer validates ``AnalyzerSettings`` at load time, the
driver uses the same validators in its declarative settings, and trace analysis is a pure
function so it can be tested on its own.

Enumerated values use the SCPI short forms the X-series returns from queries ("POS", "MAXH"), so
a setting read back from the instrument compares equal to the one that was written.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

# --- instrument limits: one home below the scenario layer, which validates acquisitions with them
from raptar_twin.analyzer_limits import (  # noqa: E402
    CENTER_RANGE_HZ,
    DATA_FORMATS,
    DETECTORS,
    INPUT_PORTS,
    MIXER_BANDS_HZ,
    POWER_SOURCES,
    RBW_RANGE_HZ,
    REFERENCE_LEVEL_RANGE_DBM,
    SPAN_RANGE_HZ,
    SWEEP_POINTS_RANGE,
    TRACE_TYPES,
    VBW_RANGE_HZ,
)
from raptar_twin.analyzer_limits import (  # noqa: F401  (re-exported: the sweep-time model)
    MIN_SWEEP_TIME_PER_POINT_S,
    SWEEP_TIME_K,
    auto_sweep_time_s,
)
from raptar_twin.errors import AnalyzerSettingError, MalformedAnswer

# A SCPI instrument answers 9.91E37 for "not a number".
SCPI_NAN = 9.91e37
# Any trace value outside this window is not a power an analyzer can display: malformed data.
PLAUSIBLE_TRACE_DBM = (-250.0, 60.0)
POWER_EXTRACTIONS = ("peak", "center")


# The auto-coupled sweep time lives with the instrument limits (the scenario checks an FMCW
# chirp against the LO's sweep rate with it); the virtual PXA sweeps with it and the dry-run plan
# estimates lab time with it.



# --- validators (pymeasure spirit: each returns the cleaned value or raises AnalyzerSettingError) ---
Validator = Callable[[object], object]


def strict_range(low: float, high: float, unit: str = "") -> Validator:
    """Accept a real number in [low, high]; bools and non-finite values are rejected."""

    suffix = f" {unit}" if unit else ""

    def check(value: object) -> float:
        if isinstance(value, bool) or not isinstance(value, (int, float, np.floating, np.integer)):
            raise AnalyzerSettingError(f"must be a number in [{low:g}, {high:g}]{suffix}, got {value!r}")
        v = float(value)
        if not math.isfinite(v) or not low <= v <= high:
            raise AnalyzerSettingError(f"must be in [{low:g}, {high:g}]{suffix}, got {v:g}")
        return v

    return check


def strict_int_range(low: int, high: int) -> Validator:
    """Accept an integer (or integral float) in [low, high]."""

    def check(value: object) -> int:
        if isinstance(value, bool):
            raise AnalyzerSettingError(f"must be an integer in [{low}, {high}], got {value!r}")
        if isinstance(value, (float, np.floating)) and float(value).is_integer():
            value = int(value)
        if not isinstance(value, (int, np.integer)) or not low <= int(value) <= high:
            raise AnalyzerSettingError(f"must be an integer in [{low}, {high}], got {value!r}")
        return int(value)

    return check


def strict_discrete_set(values: Sequence[str]) -> Validator:
    """Accept one of ``values`` (case-insensitive, returned in canonical spelling)."""
    canonical = {v.upper(): v for v in values}

    def check(value: object) -> str:
        if isinstance(value, str) and value.strip().upper() in canonical:
            return canonical[value.strip().upper()]
        raise AnalyzerSettingError(f"must be one of {', '.join(values)}, got {value!r}")

    return check


def strict_bool(value: object) -> bool:
    if isinstance(value, (bool, np.bool_)):
        return bool(value)
    raise AnalyzerSettingError(f"must be true or false, got {value!r}")


# --- response parsers (raise MalformedAnswer on anything that is not a clean value) -----------
def parse_number(text: str) -> float:
    """Parse an NR1/NR2/NR3 response ("+6.05000000E+010"); reject NaN, inf and SCPI's 9.91E37."""
    try:
        v = float(text.strip())
    except ValueError:
        raise MalformedAnswer(f"not a number: {text!r}") from None
    if not math.isfinite(v) or abs(v) >= SCPI_NAN * 0.999:
        raise MalformedAnswer(f"not a finite number: {text!r}")
    return v


def parse_numbers(text: str) -> np.ndarray:
    """A comma-separated list of numbers (an ASCII trace), each as :func:`parse_number` takes it;
    numpy parses the whole list at once, and a bad entry is named by the per-value parse."""
    tokens = text.split(",")
    try:
        values = np.array(tokens, dtype=float)
    except ValueError:
        values = None
    if values is None or not np.all(np.abs(values) < SCPI_NAN * 0.999):  # NaN compares False
        return np.array([parse_number(t) for t in tokens], dtype=float)  # raises, naming it
    return values


def parse_int(text: str) -> int:
    v = parse_number(text)
    if not v.is_integer():
        raise MalformedAnswer(f"not an integer: {text!r}")
    return int(v)


def parse_bool(text: str) -> bool:
    t = text.strip().upper()
    if t in ("1", "ON"):
        return True
    if t in ("0", "OFF"):
        return False
    raise MalformedAnswer(f"not a boolean: {text!r}")


def parse_token(text: str) -> str:
    t = text.strip().strip('"').upper()
    if not t:
        raise MalformedAnswer("empty response")
    return t


def parse_data_format(text: str) -> str:
    """``:FORM:DATA?`` answers "ASC,8" on the X-series (and "REAL,32"); normalize to DATA_FORMATS."""
    t = parse_token(text).replace(" ", "")
    if t.startswith("ASC"):
        return "ASC"
    if t in ("REAL,32",):
        return "REAL,32"
    raise MalformedAnswer(f"unsupported data format {text!r}; supported: {', '.join(DATA_FORMATS)}")


def format_number(value: float | int) -> str:
    """Numbers as the driver sends them: integers as NR1, reals as NR2 with a decimal point
    ("60500000000.0", "-10.0"; NR3 only outside %.12g's fixed range), no unit suffix."""
    if isinstance(value, (int, np.integer)) and not isinstance(value, bool):
        return str(int(value))
    text = f"{float(value):.12g}"
    if "e" in text:
        return f"{float(value):.12E}"
    return text if "." in text else text + ".0"


# --- value types ------------------------------------------------------------------------------
_CHECKS: dict[str, Validator] = {
    "center_hz": strict_range(*CENTER_RANGE_HZ, unit="Hz"),
    "span_hz": strict_range(*SPAN_RANGE_HZ, unit="Hz"),
    "rbw_hz": strict_range(*RBW_RANGE_HZ, unit="Hz"),
    "vbw_hz": strict_range(*VBW_RANGE_HZ, unit="Hz"),
    "detector": strict_discrete_set(DETECTORS),
    "trace_type": strict_discrete_set(TRACE_TYPES),
    "sweep_points": strict_int_range(*SWEEP_POINTS_RANGE),
    "reference_level_dbm": strict_range(*REFERENCE_LEVEL_RANGE_DBM, unit="dBm"),
    "data_format": strict_discrete_set(DATA_FORMATS),
    "input_port": strict_discrete_set(INPUT_PORTS),
    "mixer_band": strict_discrete_set(tuple(MIXER_BANDS_HZ)),
    "power_from": strict_discrete_set(POWER_SOURCES),
}


@dataclass(frozen=True)
class AnalyzerSettings:
    """What ``SpectrumAnalyzer.configure`` sets once per campaign (and ``read_settings`` returns).

    Defaults: a CW tone of the DUT at 60.5 GHz seen through the WR-15 harmonic mixer (V band);
    20 MHz span and 1 MHz RBW keep the tone well inside the trace even with a few MHz of DUT
    frequency error; positive-peak detector + MAX HOLD as in the published method.
    ``power_from`` is how the driver extracts P_rx, not an instrument setting: "trace" analyzes
    the fetched trace, "marker" reads marker 1 after a peak search (``:CALC:MARK1:MAX``).
    """

    center_hz: float = 60.5e9
    span_hz: float = 20e6
    rbw_hz: float = 1e6
    vbw_hz: float = 1e6
    detector: str = "POS"
    trace_type: str = "MAXH"
    sweep_points: int = 1001
    reference_level_dbm: float = -10.0
    data_format: str = "ASC"
    input_port: str = "EMIX"  # RF = the analyzer's own RF input; then mixer_band is not sent
    mixer_band: str = "V"
    power_from: str = "trace"

    def __post_init__(self) -> None:
        for name, check in _CHECKS.items():
            try:
                object.__setattr__(self, name, check(getattr(self, name)))
            except ValueError as exc:
                raise AnalyzerSettingError(f"{name}: {exc}") from None
        if self.input_port == "EMIX":
            low, high = MIXER_BANDS_HZ[self.mixer_band]
            start, stop = self.center_hz - self.span_hz / 2, self.center_hz + self.span_hz / 2
            if start < low or stop > high:
                raise AnalyzerSettingError(
                    f"center_hz/span_hz: sweep {start:g}..{stop:g} Hz leaves mixer band "
                    f"{self.mixer_band} ({low:g}..{high:g} Hz)"
                )


@dataclass(frozen=True)
class Acquisition:
    """One MAX-HOLD acquisition: the extracted received power and the trace it came from.

    ``started_s``/``finished_s`` are on the clock passed to ``acquire`` (sim or wall time).
    ``noise_floor_dbm`` is the median of the trace away from the peak (see ``analyze_trace``).
    """

    power_dbm: float
    freq_hz: float
    trace_dbm: tuple[float, ...]
    sweep_time_s: float
    hold_count: int
    center_hz: float
    span_hz: float
    rbw_hz: float
    noise_floor_dbm: float
    started_s: float
    finished_s: float
    #: The dwell the acquisition used: the requested one, or where a :class:`ConvergedDwell` stopped.
    dwell_s: float | None = None
    #: Growth of the extracted power (dB) between the last trace reads of a converged dwell.
    increments_db: tuple[float, ...] | None = None

    @property
    def snr_db(self) -> float:
        return self.power_dbm - self.noise_floor_dbm

    def trace_frequencies_hz(self) -> np.ndarray:
        return trace_frequencies_hz(self.center_hz, self.span_hz, len(self.trace_dbm))


#: The fraction of an FMCW band's buckets an adaptive dwell may leave unconverged.
BAND_LOW_QUANTILE = 0.05


@dataclass(frozen=True)
class ConvergedDwell:
    """A dwell that ends when MAX HOLD has converged, instead of after a fixed time.

    The driver reads the held trace every ``poll_s`` from the trigger on and stops at the first
    read at or after ``min_s`` whose last ``stable_reads`` increments of the extracted power were
    each below ``tolerance_db``, or at ``max_s``. A tone well above the noise reaches its level in
    the first sweep; what keeps growing is the noise maximum, whose growth is what is bounded.

    ``band_hz`` (an FMCW DUT's occupied band within the span): the held trace fills bucket by
    bucket as chirps meet the sweeping LO, so one converged bin says nothing about the rest;
    then the band's low held level (``band_level_db``: the level all but
    ``BAND_LOW_QUANTILE`` of the band's buckets reach) must have stopped growing as well. While
    more than that fraction of buckets is unfilled the low level sits among them and rises each
    time chirps land in them; a mean over the band would be dominated by the filled majority
    and stop while a tenth of the band still held only pulse tails.
    """

    min_s: float = 1.0
    max_s: float = 20.0
    tolerance_db: float = 0.05
    stable_reads: int = 3
    poll_s: float = 0.25
    band_hz: tuple[float, float] | None = None

    def __post_init__(self) -> None:
        for name in ("min_s", "max_s", "tolerance_db", "poll_s"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) or v <= 0:
                raise AnalyzerSettingError(f"{name}: must be a positive number, got {v!r}")
        if self.max_s < self.min_s:
            raise AnalyzerSettingError(f"max_s: must be >= min_s ({self.min_s:g}), got {self.max_s:g}")
        if isinstance(self.stable_reads, bool) or not isinstance(self.stable_reads, int) \
                or self.stable_reads < 1:
            raise AnalyzerSettingError(f"stable_reads: must be an integer >= 1, got {self.stable_reads!r}")
        if self.band_hz is not None and not (len(self.band_hz) == 2 and all(
                math.isfinite(f) for f in self.band_hz) and self.band_hz[0] < self.band_hz[1]):
            raise AnalyzerSettingError(f"band_hz: must be (low, high) with low < high, got {self.band_hz!r}")

    def converged(self, increments_db: Sequence[float]) -> bool:
        """The last ``stable_reads`` increments are each below the tolerance."""
        tail = list(increments_db)[-self.stable_reads:]
        return len(tail) == self.stable_reads and all(d < self.tolerance_db for d in tail)

    def band_level_db(self, trace_dbm: Sequence[float], center_hz: float,
                      span_hz: float) -> float | None:
        """The ``BAND_LOW_QUANTILE`` quantile (dB) of the trace points in ``band_hz``; None
        without a band (or when no point lies in it)."""
        if self.band_hz is None:
            return None
        t = np.asarray(trace_dbm, dtype=float)
        f = trace_frequencies_hz(center_hz, span_hz, t.size)
        inside = (f >= self.band_hz[0]) & (f <= self.band_hz[1])
        if not inside.any():
            return None
        return float(np.quantile(t[inside], BAND_LOW_QUANTILE))


def trace_frequencies_hz(center_hz: float, span_hz: float, points: int) -> np.ndarray:
    """Frequency of each trace point: ``points`` evenly spaced from start to stop (inclusive)."""
    if points == 1:
        return np.array([float(center_hz)])
    return center_hz - span_hz / 2 + span_hz * np.arange(points) / (points - 1)


# Bins within this many RBWs of the peak belong to the tone, not the floor.
FLOOR_EXCLUSION_RBW = 3.0


def analyze_trace(
    trace_dbm: Sequence[float],
    center_hz: float,
    span_hz: float,
    rbw_hz: float,
    extraction: str = "peak",
) -> tuple[float, float, float]:
    """Return (power_dbm, freq_hz, noise_floor_dbm) of a trace.

    ``extraction``: "peak" = the largest trace point (a MAX-HOLD tone's level, robust to a small
    DUT frequency offset); "center" = the point nearest the centre frequency (a marker at fc).
    Raises MalformedAnswer (a ValueError) for a trace that is empty, non-finite or outside any
    displayable level.
    """
    if extraction not in POWER_EXTRACTIONS:
        raise AnalyzerSettingError(f"extraction must be one of {', '.join(POWER_EXTRACTIONS)}, got {extraction!r}")
    t = np.asarray(trace_dbm, dtype=float)
    if t.ndim != 1 or t.size == 0:
        raise MalformedAnswer("trace is empty")
    if not np.all(np.isfinite(t)):
        raise MalformedAnswer("trace contains non-finite values")
    low, high = PLAUSIBLE_TRACE_DBM
    if t.min() < low or t.max() > high:
        raise MalformedAnswer(f"trace values outside [{low:g}, {high:g}] dBm")
    f = trace_frequencies_hz(center_hz, span_hz, t.size)
    i = int(np.argmax(t)) if extraction == "peak" else int(np.argmin(np.abs(f - center_hz)))
    away = np.abs(f - f[i]) > FLOOR_EXCLUSION_RBW * rbw_hz
    floor = float(np.median(t[away])) if np.any(away) else float("nan")
    return float(t[i]), float(f[i]), floor
