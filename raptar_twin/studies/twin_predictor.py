"""A measured run opened for the twin as its predictor (``campaign.twin_prediction``).

The predictor (the RF model at journaled joints, for an as-built rig, and the noise model of its
readings) lives with the campaign, which judges each reading with it while a scan runs; this
module opens a finished run for replay and calibration, and names the predictor for the studies.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from raptar_twin.campaign.twin_prediction import (  # noqa: F401 - the studies import them from here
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
