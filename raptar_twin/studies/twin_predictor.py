"""The twin as a predictor of a measured run: the RF model at journaled joints, for an as-built rig.

A run's journal holds the executed joints of every point (``q_rad``). Forward kinematics of them
in the nominal scene gives the flange pose; the as-built bracket (nominal plus an error) turns it
into the probe aperture's pose, the as-built DUT pose is the nominal one displaced, and the
scenario's RF model (multipath, installation scatterers, near field: the twin's physics) gives
the tone at the analyzer. What the analyzer then *reads* is that tone through a MAX HOLD in
receiver noise (``rf.reading``): the prediction is the expected reading, and its 1-sigma spread
(hold statistics, analyzer jitter, DUT drift) is the noise model the residuals are judged by.

The as-built values (``scenario.as_built.AsBuilt``) are parameters of every prediction; the
predictor itself starts from the nominal rig and a chain level of 0, whatever the scenario
states, so a calibration never sees the values a run was made with.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from raptar_twin.campaign.twin_prediction import (  # noqa: F401 - the studies' names for them
    NO_NOISE_MW,
    PointInputs,
    TwinPredictor,
    pose_deviation,
)
from raptar_twin.errors import ScenarioError
from raptar_twin.records import PointRecord
from raptar_twin.run_layout import RunLayout
from raptar_twin.scenario.spec import Scenario


@dataclass(frozen=True)
class MeasuredRun:
    """A run ready to be replayed or calibrated from: its records, points and predictor inputs."""

    run_dir: Path
    scenario: Scenario
    records: tuple[PointRecord, ...]
    points: tuple
    inputs: tuple[PointInputs, ...]
    meta: dict


def load_measured_run(run_dir: str | Path) -> MeasuredRun:
    """Open a run for replay or calibration; refuse (ScenarioError, nothing written) a run that
    is incomplete (points never reached, a last attempt that was a fault) or whose measured
    points have no journaled joints (nothing to put through the kinematics)."""
    from raptar_twin.campaign.refine import journaled_points
    from raptar_twin.campaign.run import open_run

    run_dir = Path(run_dir)
    if not RunLayout(run_dir).journal.exists():
        raise ScenarioError(str(run_dir), RunLayout.JOURNAL,
                            "missing; not a raptar-twin run directory")
    run = open_run(run_dir)
    journal = str(RunLayout(run_dir).journal)
    completeness = run.completeness
    if not completeness.accounted:
        raise ScenarioError(journal, "records", f"incomplete run ({completeness.summary()}); "
                            "finish it (run --resume) before replaying or calibrating")
    valid = [r for r in run.records if r.valid]
    if not valid:
        raise ScenarioError(journal, "records", "no valid measured point")
    no_joints = [r.index for r in valid if r.q_rad is None]
    if no_joints:
        raise ScenarioError(journal, "q_rad", f"{len(no_joints)} of {len(valid)} measured points "
                            f"have no measured joints (first: index {no_joints[0]}); replay and "
                            "calibration need the executed joints of every point")
    points = tuple(journaled_points(run.scenario.grid, run.records))
    inputs = tuple(TwinPredictor.cached(run.scenario).inputs(run.records, points))
    return MeasuredRun(run_dir, run.scenario, run.records, points, inputs, run.meta)
