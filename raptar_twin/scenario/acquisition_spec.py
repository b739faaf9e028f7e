"""The ``[acquisition]`` section: the analyzer settings, the fixed or adaptive dwell and the
link-budget bounds of a valid reading."""

from __future__ import annotations

from dataclasses import dataclass

from raptar_twin.analyzer_limits import (
    MIXER_BANDS_HZ,
    POWER_SOURCES,
    RBW_RANGE_HZ,
    REFERENCE_LEVEL_RANGE_DBM,
    SPAN_RANGE_HZ,
    SWEEP_POINTS_RANGE,
    VBW_RANGE_HZ,
)
from raptar_twin.records import PLAUSIBLE_POWER_DBM
from raptar_twin.toml_table import Table


# The DUT is measured through an external harmonic mixer: its centre lies in one of their bands.
MIXED_RANGE_HZ = (min(lo for lo, _ in MIXER_BANDS_HZ.values()),
                  max(hi for _, hi in MIXER_BANDS_HZ.values()))


#: How long the analyzer holds at a point: "fixed" = ``dwell_s``; "adaptive" = until the MAX-HOLD
#: reading has converged (``dwell_min_s`` .. ``dwell_max_s``, see ``ConvergedDwell``).
DWELL_MODES = ("fixed", "adaptive")
#: The fields only an adaptive dwell reads (refused with a fixed one: they would be ignored).
ADAPTIVE_DWELL_FIELDS = ("dwell_min_s", "dwell_max_s", "dwell_tolerance_db", "dwell_stable_reads",
                         "dwell_poll_s", "dwell_converged_on")
#: What must stop growing before an adaptive dwell ends: the reading ("peak", the tone's rule),
#: or with an FMCW DUT also the held trace over the chirp's band ("band", the default; a CW
#: tone has no band, so it is the peak rule there).
DWELL_CONVERGENCE = ("band", "peak")


@dataclass(frozen=True)
class AcquisitionSpec:
    dwell_s: float = 20.0
    dwell: str = "fixed"
    dwell_min_s: float = 1.0
    dwell_max_s: float = 20.0
    dwell_tolerance_db: float = 0.05  # largest growth of P_rx per trace read that counts as flat
    dwell_stable_reads: int = 3  # consecutive flat trace reads that end the dwell
    dwell_poll_s: float = 0.25  # trace read interval (a 1001-point trace transfer takes ~10 ms)
    dwell_converged_on: str = "band"
    center_freq_hz: float = 60.5e9
    span_hz: float = 20e6
    rbw_hz: float = 1e6
    vbw_hz: float = 1e6
    sweep_points: int = 1001
    reference_level_dbm: float = -10.0
    power_min_dbm: float = -90.0  # link-budget bounds for the validity check
    power_max_dbm: float = -10.0
    #: A reading less than this far above the analyzer's noise-floor estimate is no signal (a
    #: DUT that stopped transmitting); None: not checked (deep nulls sit at the floor).
    min_snr_db: float | None = None
    timeout_s: float = 10.0
    power_from: str = "trace"  # "trace": the fetched trace's peak; "marker": marker 1 peak search

    @property
    def adaptive(self) -> bool:
        return self.dwell == "adaptive"


def read_acquisition(t: Table) -> AcquisitionSpec:
    d = AcquisitionSpec()
    dwell = t.string("dwell", d.dwell, choices=DWELL_MODES)
    if dwell == "fixed":
        stray = next((k for k in ADAPTIVE_DWELL_FIELDS if t.has(k)), None)
        if stray is not None:
            raise t.error(stray, 'only read with dwell = "adaptive"; with a fixed dwell set '
                          'dwell_s')
    elif t.has("dwell_s"):
        raise t.error("dwell_s", 'not read with dwell = "adaptive"; dwell_min_s and dwell_max_s '
                      'bound the dwell')
    spec = AcquisitionSpec(
        dwell_s=t.number("dwell_s", d.dwell_s, gt=0.0, le=3600.0),
        dwell=dwell,
        dwell_min_s=t.number("dwell_min_s", d.dwell_min_s, gt=0.0, le=3600.0),
        dwell_max_s=t.number("dwell_max_s", d.dwell_max_s, gt=0.0, le=3600.0),
        dwell_tolerance_db=t.number("dwell_tolerance_db", d.dwell_tolerance_db, gt=0.0, le=10.0),
        dwell_stable_reads=t.number("dwell_stable_reads", d.dwell_stable_reads, integer=True,
                                    ge=1, le=1000),
        dwell_poll_s=t.number("dwell_poll_s", d.dwell_poll_s, ge=0.01, le=60.0),
        dwell_converged_on=t.string("dwell_converged_on", d.dwell_converged_on,
                                    choices=DWELL_CONVERGENCE),
        center_freq_hz=t.number("center_freq_hz", d.center_freq_hz, ge=MIXED_RANGE_HZ[0],
                                 le=MIXED_RANGE_HZ[1]),
        span_hz=t.number("span_hz", d.span_hz, ge=SPAN_RANGE_HZ[0], le=SPAN_RANGE_HZ[1]),
        rbw_hz=t.number("rbw_hz", d.rbw_hz, ge=RBW_RANGE_HZ[0], le=RBW_RANGE_HZ[1]),
        vbw_hz=t.number("vbw_hz", d.vbw_hz, ge=VBW_RANGE_HZ[0], le=VBW_RANGE_HZ[1]),
        sweep_points=t.number("sweep_points", d.sweep_points, integer=True,
                              ge=SWEEP_POINTS_RANGE[0], le=SWEEP_POINTS_RANGE[1]),
        reference_level_dbm=t.number("reference_level_dbm", d.reference_level_dbm,
                                     ge=REFERENCE_LEVEL_RANGE_DBM[0],
                                     le=REFERENCE_LEVEL_RANGE_DBM[1]),
        # Within what a journal may hold: a bound outside it could pass readings no file keeps.
        power_min_dbm=t.number("power_min_dbm", d.power_min_dbm, ge=PLAUSIBLE_POWER_DBM[0],
                               le=PLAUSIBLE_POWER_DBM[1]),
        power_max_dbm=t.number("power_max_dbm", d.power_max_dbm, ge=PLAUSIBLE_POWER_DBM[0],
                               le=PLAUSIBLE_POWER_DBM[1]),
        min_snr_db=t.number("min_snr_db", d.min_snr_db, ge=0.0, le=60.0),
        timeout_s=t.number("timeout_s", d.timeout_s, gt=0.0, le=600.0),
        power_from=t.string("power_from", d.power_from, choices=POWER_SOURCES),
    )
    if spec.power_min_dbm >= spec.power_max_dbm:
        raise t.error("power_min_dbm", "must be below acquisition.power_max_dbm")
    if spec.dwell_max_s < spec.dwell_min_s:
        raise t.error("dwell_max_s", f"must not be below acquisition.dwell_min_s "
                      f"({spec.dwell_min_s:g})")
    t.finish()
    return spec
