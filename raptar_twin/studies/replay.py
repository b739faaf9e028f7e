"""Replay a measured run through the twin: where measurement and model disagree, point by point.

For every measured point (lab or twin) the twin predicts the reading at the journaled executed
joints and at the planned pose (``studies.twin_predictor``), for the as-built rig the run's
scenario states, or a calibrated profile's (``profile=``): predicted power, residual (measured
minus predicted), how far the executed probe pose lies from the commanded grid pose (mm, deg;
forward kinematics of the measured joints through the as-built bracket: the robot's placement
error plus the bracket's), and a flag where the residual
exceeds ``flag_sigma`` times the noise model's 1-sigma of that reading.

The noise model (``rf.reading``) is the spread of one reading about its expectation: the MAX-HOLD
statistics of the tone in receiver noise (from its SNR and sweep count), the analyzer's
amplitude jitter and the DUT's output drift, all from the scenario's ``[rf]``. A repeat scan of
the same cell differs from the first by sqrt(2) of that per point; a single scan's residual
against the noise-free prediction by one sigma, so 3 sigma flags a point by chance with
probability 0.27 %. Robot repeatability is not in it: the prediction uses the executed joints.

Outputs in the run directory, each written atomically: ``replay.csv``, ``replay.json``,
``plots/replay_residuals.png`` (residual maps at the executed and at the planned poses), a
"Replay" section at the end of ``report.md`` (replaced on every replay; ``report`` rewrites
the report without it), and per-point variables in ``run.nc`` when the run has one.
"""

from __future__ import annotations

import csv
import io
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from raptar_twin.errors import InvalidSetting
from raptar_twin.files import refuse_foreign_entries, write_json_atomic, write_text_atomic
from raptar_twin.run_layout import RunLayout
from raptar_twin.scenario.as_built import (
    AsBuilt,
    ProfileFile,
    check_same_rig,
    load_profile_file,
    scenario_as_built,
)
from raptar_twin.studies.figure_files import save_figure
from raptar_twin.studies.residual_statistics import rms
from raptar_twin.studies.twin_predictor import (
    TwinPredictor,
    load_measured_run,
    pose_deviation,
)

FLAG_SIGMA = 3.0
_SECTION_START, _SECTION_END = "<!-- replay -->", "<!-- /replay -->"
CSV_FIELDS = ("index", "phi_deg", "theta_deg", "radius_m", "measured_dbm", "predicted_dbm",
              "residual_db", "predicted_planned_dbm", "residual_planned_db", "sigma_db",
              "z_score", "flagged", "position_deviation_mm", "angle_deviation_deg")


@dataclass(frozen=True)
class ReplayPoint:
    index: int
    phi_deg: float
    theta_deg: float
    radius_m: float
    measured_dbm: float
    predicted_dbm: float  # at the executed joints
    residual_db: float  # measured - predicted
    predicted_planned_dbm: float  # at the planned pose
    residual_planned_db: float
    sigma_db: float  # the noise model's 1 sigma of this reading
    z_score: float  # residual / sigma
    flagged: bool
    position_deviation_mm: float  # executed vs planned probe aperture
    angle_deviation_deg: float

    def row(self) -> list:
        return [getattr(self, f) for f in CSV_FIELDS]


@dataclass(frozen=True)
class ReplayResult:
    run_dir: Path
    scenario: str
    as_built: AsBuilt
    as_built_from: str  # "scenario" or the profile file
    flag_sigma: float
    points: tuple[ReplayPoint, ...]

    @property
    def flagged(self) -> tuple[int, ...]:
        return tuple(p.index for p in self.points if p.flagged)

    def summary(self) -> dict:
        res = np.array([p.residual_db for p in self.points])
        planned = np.array([p.residual_planned_db for p in self.points])
        dev = np.array([p.position_deviation_mm for p in self.points])
        ang = np.array([p.angle_deviation_deg for p in self.points])
        return {"run_dir": str(self.run_dir), "scenario": self.scenario,
                "as_built_from": self.as_built_from, "as_built": self.as_built.to_json_dict(),
                "points": len(self.points), "flag_sigma": self.flag_sigma,
                "flagged": list(self.flagged),
                "mean_residual_db": float(res.mean()), "mae_db": float(np.abs(res).mean()),
                "rms_db": rms(res),
                "mae_planned_db": float(np.abs(planned).mean()),
                "sigma_db_median": float(np.median([p.sigma_db for p in self.points])),
                "position_deviation_mm_max": float(dev.max()),
                "angle_deviation_deg_max": float(ang.max())}

    def to_json_dict(self) -> dict:
        return self.summary() | {"rows": [dict(zip(CSV_FIELDS, p.row())) for p in self.points]}

    def figures(self) -> dict:
        return {"replay_residuals": residual_figure(self)}


def replay_run(run_dir: str | Path, *, profile: str | Path | ProfileFile | None = None,
               flag_sigma: float = FLAG_SIGMA, write: bool = True) -> ReplayResult:
    """Replay a run (see the module docstring). Refused, before anything is written, for an
    incomplete run, one without measured joints, or a profile fitted on another rig."""
    if not flag_sigma > 0:
        raise InvalidSetting(f"flag_sigma must be > 0, got {flag_sigma!r}")
    run = load_measured_run(run_dir)
    if profile is not None:
        if not isinstance(profile, ProfileFile):
            profile = load_profile_file(profile)
        check_same_rig(run.scenario, profile, f"run {run.run_dir}")
        as_built, source = profile.as_built, profile.path
    else:
        as_built, source = scenario_as_built(run.scenario), "scenario"
    predictor = TwinPredictor.cached(run.scenario)
    inputs = run.inputs
    predicted, sigma = predictor.predict(inputs, as_built)
    planned, _ = predictor.predict(inputs, as_built, planned=True)
    T_off = predictor.bracket(as_built)
    by_index = {p.index: p for p in run.points}
    points = []
    for k, p in enumerate(inputs):
        measured = p.measured_dbm
        residual = measured - float(predicted[k])
        # Where the probe really was (as-built bracket on the executed flange) against the grid
        # pose it was commanded to (the plan's flange through the nominal bracket).
        d_mm, d_deg = pose_deviation(p.flange_executed @ T_off,
                                     p.flange_planned @ predictor.T_offset_nominal)
        pt = by_index[p.index]
        points.append(ReplayPoint(
            p.index, pt.phi_deg, pt.theta_deg, pt.radius_m, measured, float(predicted[k]),
            residual, float(planned[k]), measured - float(planned[k]), float(sigma[k]),
            residual / float(sigma[k]), abs(residual) > flag_sigma * float(sigma[k]),
            d_mm, d_deg))
    result = ReplayResult(run.run_dir, run.scenario.name, as_built, source, flag_sigma,
                          tuple(points))
    if write:
        write_replay(result)
    return result


def write_replay(result: ReplayResult) -> None:
    layout = RunLayout(result.run_dir)
    refuse_foreign_entries(layout.run_dir)  # a link in it: the writes would land elsewhere
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(CSV_FIELDS)
    for p in result.points:
        w.writerow([_csv(v) for v in p.row()])
    write_text_atomic(layout.replay_csv, buf.getvalue())
    write_json_atomic(layout.replay_json, result.to_json_dict())
    save_figure(residual_figure(result), layout.replay_plot, dpi=120)
    report = layout.report
    if report.exists():
        write_text_atomic(report, with_section(report.read_text(encoding="utf-8"),
                                               replay_markdown(result)))
    if layout.dataset.exists():
        from raptar_twin.analysis.dataset import add_point_variables

        def by(attr):
            return {p.index: float(getattr(p, attr)) for p in result.points}

        add_point_variables(layout.dataset, {
            "replay_predicted_dbm": (by("predicted_dbm"), "dBm",
                                     "twin's expected reading at the executed joints"),
            "replay_residual_db": (by("residual_db"), "dB", "measured - replay_predicted_dbm"),
            "replay_sigma_db": (by("sigma_db"), "dB", "noise model 1 sigma of the reading"),
            "replay_flagged": (by("flagged"), "1",
                               f"1 where |residual| > {result.flag_sigma:g} sigma"),
            "replay_position_deviation_mm": (by("position_deviation_mm"), "mm",
                                             "executed vs planned probe aperture position"),
            "replay_angle_deviation_deg": (by("angle_deviation_deg"), "deg",
                                           "executed vs planned probe orientation")})


def _csv(v):
    if isinstance(v, bool):
        return int(v)
    if isinstance(v, float):
        return repr(v) if math.isfinite(v) else ""
    return v


def with_section(text: str, section: str) -> str:
    """``text`` with its replay section replaced by (or appended as) ``section``."""
    start, end = text.find(_SECTION_START), text.find(_SECTION_END)
    if start >= 0 and end > start:
        text = text[:start].rstrip("\n") + "\n" + text[end + len(_SECTION_END):].lstrip("\n")
    return f"{text.rstrip()}\n\n{_SECTION_START}\n{section.rstrip()}\n{_SECTION_END}\n"


def replay_markdown(result: ReplayResult) -> str:
    s = result.summary()
    flagged = ", ".join(str(i) for i in result.flagged) or "none"
    return "\n".join([
        "## Replay", "",
        f"The twin at the executed joints, as-built rig from {s['as_built_from']}: residual "
        f"(measured - predicted) mean {s['mean_residual_db']:+.3f} dB, MAE {s['mae_db']:.3f} dB, "
        f"RMS {s['rms_db']:.3f} dB (at the planned poses: MAE {s['mae_planned_db']:.3f} dB); "
        f"noise model 1 sigma {s['sigma_db_median']:.3f} dB (median). Executed vs planned probe "
        f"pose: at most {s['position_deviation_mm_max']:.3f} mm, "
        f"{s['angle_deviation_deg_max']:.3f} deg.", "",
        f"Points beyond {result.flag_sigma:g} sigma: {flagged}.", "",
        f"![replay residuals]({RunLayout.REPLAY_PLOT})", ""])


def residual_figure(result: ReplayResult):
    """Residual maps (phi, theta per shell) at the executed and at the planned poses; flagged
    points ringed."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    radii = sorted({p.radius_m for p in result.points})
    fig = Figure(figsize=(10, 3.6 * len(radii)), layout="constrained")
    FigureCanvasAgg(fig)
    limit = max(0.5, max(abs(p.residual_db) for p in result.points),
                max(abs(p.residual_planned_db) for p in result.points))
    for row, radius in enumerate(radii):
        pts = [p for p in result.points if p.radius_m == radius]
        phi = np.array([p.phi_deg % 360.0 for p in pts])
        theta = np.array([p.theta_deg for p in pts])
        for col, (attr, what) in enumerate((("residual_db", "executed joints"),
                                            ("residual_planned_db", "planned poses"))):
            ax = fig.add_subplot(len(radii), 2, 2 * row + col + 1)
            values = np.array([getattr(p, attr) for p in pts])
            sc = ax.scatter(phi, theta, c=values, cmap="RdBu_r", vmin=-limit, vmax=limit, s=90,
                            edgecolors="k", linewidths=0.3)
            flagged = np.array([p.flagged for p in pts])
            if col == 0 and flagged.any():
                ax.scatter(phi[flagged], theta[flagged], s=260, facecolors="none",
                           edgecolors="k", linewidths=1.6, label=f"> {result.flag_sigma:g} sigma")
                ax.legend(loc="upper right", fontsize=8)
            ax.set_xlim(-10, 370)
            ax.set_ylim(max(theta.max(), 10) + 10, -10)
            ax.set_xlabel("phi (deg)")
            ax.set_ylabel("theta (deg)")
            ax.set_title(f"r = {radius * 100:g} cm: measured - twin at the {what}", fontsize=10)
            fig.colorbar(sc, ax=ax, label="residual (dB)")
    fig.suptitle(f"Replay of {result.scenario} (as-built from {Path(result.as_built_from).name})",
                 fontsize=11)
    return fig

