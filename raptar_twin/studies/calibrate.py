"""Calibrate the as-built rig from measured runs: a least-squares fit of the twin to the journal.

``calibrate RUN_DIR [RUN_DIR...]`` fits the as-built parameters (``scenario.as_built``: chain
level, bracket translation and rotation, DUT offset, optionally the DUT pattern's beamwidth
scale) so that the twin's expected readings at the journaled executed joints
(``studies.twin_predictor``) match the measured powers of every run at once (the runs must come
from one rig; each is predicted with its own scenario). Residuals are whitened by the noise
model's covariance (generalized least squares): the independent spread of each reading on the
diagonal and the DUT drift, an Ornstein-Uhlenbeck process in lab time, between readings. The
drift is what an ordinary weighted fit gets wrong: over a 20-minute scan it is a slowly varying
offset that follows the scan order, which the geometry can mimic; whitened, it costs the chain
level its share of uncertainty instead of biasing the bracket. A good fit has a reduced
chi-square near 1.

Uncertainty: the Jacobian J of the weighted residuals at the solution (forward differences, a
step far below the parameters' scale and far above the model's rounding) gives the covariance
``s^2 (J^T J)^-1`` with ``s^2`` the residual variance (chi-square per degree of freedom), hence
the standard errors and correlations. Identifiability: the columns of J are normalized; a
parameter carried by an eigenvector of the normalized ``J^T J`` whose eigenvalue is below
``SINGULAR_EIGENVALUE`` (no combination of the data tells it from the others), or with no
sensitivity at all, is not identifiable: it is dropped (kept nominal, not written to the
profile) and the fit is redone, with a warning. A pair correlated beyond ``WARN_CORRELATION``
is identified only jointly: both are kept, with a warning. The bracket's z (the probe-DUT
distance) enters through the standing wave between horn and board, periodic in half a
wavelength: the fit starts from each minimum of a scan over it (:func:`_radial_starts`) and
warns when branches fit equally well, choosing the one nearest the nominal rig (the bracket
passed its inspection). The posterior then has a mode at each branch, so the covariance adds
the spread of the fitted branches about the chosen one, each weighted by its likelihood
(:func:`_branch_spread`): the reported uncertainty spans what the data cannot tell apart.

The result is written as a calibrated profile (``scenario.as_built``), which ``run``,
``replay``, ``sweep`` and ``reproduce`` accept as ``--profile FILE``.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from datetime import UTC, datetime
from pathlib import Path

import numpy as np

from raptar_twin.errors import ScenarioError, unknown_choice
from raptar_twin.files import write_bytes_atomic
from raptar_twin.run_layout import RunLayout
from raptar_twin.scenario.as_built import (
    GROUP_INDEX,
    PARAMETER_GROUPS,
    AsBuilt,
    profile_document,
    rig_fingerprint,
)
from raptar_twin.studies.residual_statistics import rms
from raptar_twin.studies.twin_predictor import (
    MeasuredRun,
    TwinPredictor,
    load_measured_run,
)

DEFAULT_GROUPS = ("chain_level", "bracket_translation", "bracket_rotation", "dut_offset")
PROFILE_NAME = "calibrated_profile.toml"
SINGULAR_EIGENVALUE = 1e-6  # of the column-normalized J^T J (1 = an orthogonal column)
WARN_CORRELATION = 0.95
# Forward-difference steps per unit: far below the parameters' scale, far above rounding.
_STEP = {"dB": 1e-3, "mm": 1e-2, "deg": 1e-2, "1": 1e-3}
_XTOL = 1e-4  # relative step that ends the fit (parameters of order 1 mm, deg, dB)
_FTOL = 1e-3  # a relative cost reduction this small is a chi-square change far below 1
_MAX_NFEV = 40
# The start scan of the bracket's z. The standing wave puts two minima in each half
# wavelength (the true distance and its mirror about the wave's phase), valleys a few tenths
# of a millimetre wide: a coarser step misses some.
_RADIAL_SCAN_MM, _RADIAL_STEP_MM = 2.5, 0.125
_CANDIDATE_CHI2 = 100.0  # scan minima this close to the best are fitted (other parameters
_MAX_STARTS = 4  # are still nominal in the scan, so its costs are only a rough ranking)
_AMBIGUOUS_CHI2 = 4.0  # two fitted branches closer than this: the data cannot choose
_SAME_BRANCH = 0.05  # fits this close (every parameter, in its unit) are one branch


@dataclass(frozen=True)
class Estimate:
    name: str
    group: str
    unit: str
    value: float
    std_error: float  # 1 sigma; nan when not identifiable
    identified: bool

    def to_json_dict(self) -> dict:
        return {"name": self.name, "group": self.group, "unit": self.unit, "value": self.value,
                "std_error": None if math.isnan(self.std_error) else self.std_error,
                "identified": self.identified}


@dataclass(frozen=True)
class CalibrationResult:
    runs: tuple[str, ...]
    groups: tuple[str, ...]  # requested
    estimates: tuple[Estimate, ...]  # every requested parameter
    fitted: tuple[str, ...]  # names of the identified parameters, in correlation order
    correlation: tuple[tuple[float, ...], ...]  # among ``fitted``
    as_built: AsBuilt
    points: int
    chi2_per_dof: float
    rms_before_db: float
    rms_after_db: float
    mae_before_db: float
    mae_after_db: float
    warnings: tuple[str, ...]
    rig_fingerprint: str
    profile_path: str | None = None

    def estimate(self, name: str) -> Estimate:
        return next(e for e in self.estimates if e.name == name)

    def to_json_dict(self) -> dict:
        return {"runs": list(self.runs), "groups": list(self.groups),
                "estimates": [e.to_json_dict() for e in self.estimates],
                "fitted": list(self.fitted),
                "correlation": [list(row) for row in self.correlation],
                "as_built": self.as_built.to_json_dict(), "points": self.points,
                "chi2_per_dof": self.chi2_per_dof, "rms_before_db": self.rms_before_db,
                "rms_after_db": self.rms_after_db, "mae_before_db": self.mae_before_db,
                "mae_after_db": self.mae_after_db, "warnings": list(self.warnings),
                "rig_fingerprint": self.rig_fingerprint, "profile_path": self.profile_path}


def check_groups(groups: Sequence[str]) -> tuple[str, ...]:
    groups = tuple(dict.fromkeys(groups))
    for g in groups:
        if g not in PARAMETER_GROUPS:
            raise ScenarioError("<calibrate>", "params", unknown_choice("parameter group", g,
                                                                        PARAMETER_GROUPS))
    if not groups:
        raise ScenarioError("<calibrate>", "params", "no parameter to fit")
    return groups


def _components(groups) -> list[tuple[int, str, str, str]]:
    """(index in AsBuilt.vector, name, group, unit) of each requested component."""
    out = []
    for g in PARAMETER_GROUPS:  # vector order, whatever order they were asked in
        if g in groups:
            names, unit = PARAMETER_GROUPS[g]
            out += [(i, n, g, unit) for i, n in zip(GROUP_INDEX[g], names)]
    return out


class _Problem:
    """Weighted residuals of every run for a parameter subset, with a cached tone evaluation."""

    def __init__(self, runs: Sequence[MeasuredRun]) -> None:
        self.runs = runs
        self.predictors = [TwinPredictor.cached(r.scenario) for r in runs]
        self.measured = np.concatenate([[p.measured_dbm for p in r.inputs] for r in runs])
        self.base = np.array(AsBuilt().vector())
        self.evaluations = 0
        # Whitening of the residuals by the noise model's covariance (block diagonal: runs are
        # independent), taken at the nominal rig: the SNR, hence sigma, barely moves in a fit.
        from scipy.linalg import block_diag, cholesky

        _mean, sigma = self.readings(self.tones(self.base))
        blocks, start = [], 0
        for pr, r in zip(self.predictors, runs):
            n = len(r.inputs)
            blocks.append(pr.covariance_db2(r.inputs, sigma[start:start + n]))
            start += n
        self.chol = cholesky(block_diag(*blocks), lower=True)

    def whiten(self, residual_db: np.ndarray) -> np.ndarray:
        from scipy.linalg import solve_triangular

        return solve_triangular(self.chol, residual_db, lower=True)

    def tones(self, full: np.ndarray) -> list[np.ndarray]:
        asb = AsBuilt.from_vector(full)
        self.evaluations += 1
        return [pr.tone_dbm([p.flange_executed for p in r.inputs], asb)
                for pr, r in zip(self.predictors, self.runs)]

    def readings(self, tones: list[np.ndarray], chain_shift_db: float = 0.0):
        means, sigmas = [], []
        for pr, r, tone in zip(self.predictors, self.runs, tones):
            m, s = pr.expected(tone + chain_shift_db, [p.sweeps for p in r.inputs])
            means.append(m)
            sigmas.append(s)
        return np.concatenate(means), np.concatenate(sigmas)


class _Objective:
    """The whitened residuals of ``comps`` and their exact Jacobian, each cached at its last
    point (least_squares asks for the residuals and the Jacobian at the same iterate)."""

    def __init__(self, problem: _Problem, comps, progress: Callable[[str], None] | None) -> None:
        self.problem, self.progress = problem, progress
        self.index = [c[0] for c in comps]
        self.steps = np.array([_STEP[c[3]] for c in comps])
        self.chain = [k for k, c in enumerate(comps) if c[2] == "chain_level"]
        self.cache: dict[bytes, tuple[list[np.ndarray], np.ndarray, np.ndarray]] = {}
        self.jacobians: dict[bytes, np.ndarray] = {}

    def full(self, x):
        v = self.problem.base.copy()
        v[self.index] = x
        return v

    def evaluate(self, x):
        key = np.asarray(x, float).tobytes()
        if key not in self.cache:
            tones = self.problem.tones(self.full(x))
            mean, sigma = self.problem.readings(tones)
            self.cache.clear()
            self.cache[key] = (tones, mean, sigma)
        return self.cache[key]

    def fun(self, x):
        _tones, mean, _sigma = self.evaluate(x)
        return self.problem.whiten(self.problem.measured - mean)

    def exact_jac(self, x):
        problem, steps = self.problem, self.steps
        tones, mean, _sigma = self.evaluate(x)
        J = np.empty((len(mean), len(x)))
        for k in range(len(x)):
            if k in self.chain:  # the chain level only shifts the tone: no RF evaluation needed
                m, _ = problem.readings(tones, steps[k])
            else:
                xk = np.array(x, float)
                xk[k] += steps[k]
                m, _ = problem.readings(problem.tones(self.full(xk)))
            J[:, k] = -problem.whiten(m - mean) / steps[k]
        if self.progress is not None:
            level = rms(problem.measured - mean)
            self.progress(f"jacobian at rms {level:.3f} dB ({problem.evaluations} model "
                          "evaluations)")
        return J

    def jac(self, x):
        # Levenberg-Marquardt with the exact Jacobian at every iterate: its first step is the
        # Gauss-Newton step, which on this nearly linear problem lands next to the solution; a
        # reused Jacobian stalls in the narrow valley of the bracket's and the DUT's z.
        key = np.asarray(x, float).tobytes()
        if key not in self.jacobians:
            self.jacobians.clear()
            self.jacobians[key] = self.exact_jac(np.asarray(x, float))
        return self.jacobians[key]


def _fit(problem: _Problem, comps, progress: Callable[[str], None] | None):
    from scipy.optimize import least_squares

    objective = _Objective(problem, comps, progress)
    x0 = np.array([problem.base[c[0]] for c in comps], dtype=float)
    fits: list[tuple[float, np.ndarray]] = []
    for start in _radial_starts(problem, comps, x0, objective.full):
        sol = least_squares(objective.fun, start, jac=objective.jac, method="lm", x_scale=1.0,
                            xtol=_XTOL, ftol=_FTOL, gtol=1e-10, max_nfev=_MAX_NFEV)
        if not any(np.max(np.abs(sol.x - x)) < _SAME_BRANCH for _, x in fits):
            fits.append((float(sol.fun @ sol.fun), sol.x))
    fits.sort(key=lambda f: f[0])
    x, notes = _chosen_branch(fits, comps)
    return x, objective.fun(x), objective.jac(x), notes, fits


def _chosen_branch(fits: Sequence[tuple[float, np.ndarray]], comps) -> tuple[np.ndarray, list[str]]:
    """The best fit, or among fits the data cannot tell apart, the one nearest the nominal."""
    notes = []
    tied = [f for f in fits if f[0] - fits[0][0] < _AMBIGUOUS_CHI2]
    if len(tied) > 1:
        # The data cannot choose: the bracket passed its inspection, so the branch nearest the
        # nominal rig is the likelier one.
        kz = [c[1] for c in comps].index("bracket_z_mm")
        tied.sort(key=lambda f: abs(f[1][kz]))
        others = ", ".join(f"{f[1][kz]:+.3f} mm (chi-square {f[0]:.1f})" for f in tied[1:])
        notes.append(f"bracket_z_mm is ambiguous (standing-wave branches fit alike): chose "
                     f"{tied[0][1][kz]:+.3f} mm (chi-square {tied[0][0]:.1f}), the branch "
                     f"nearest the nominal, over {others}; the standard errors span the "
                     f"branches")
    return tied[0][1], notes


def posterior_covariance(residuals: np.ndarray, jacobian: np.ndarray,
                         fits: Sequence[tuple[float, np.ndarray]],
                         x: np.ndarray) -> tuple[np.ndarray, float]:
    """The fitted parameters' covariance about the chosen fit ``x`` and the residual variance
    s^2 it is scaled by: the chosen mode's curvature, s^2 (J^T J)^-1, plus the spread of the
    other fitted branches (:func:`_branch_spread`). ``fits`` are (chi-square, parameters) of
    every distinct local minimum found, the chosen one among them."""
    dof = len(residuals) - len(x)
    s2 = float(residuals @ residuals) / dof
    curvature = s2 * np.linalg.inv(jacobian.T @ jacobian)
    return curvature + _branch_spread(fits, x, s2), s2


def _branch_spread(fits: Sequence[tuple[float, np.ndarray]], x: np.ndarray,
                   s2: float) -> np.ndarray:
    """Covariance of the fitted branches about the chosen one ``x``, each weighted by its
    likelihood exp(-delta chi-square / 2 s^2): with several standing-wave branches the
    posterior has a mode at each, and a standard error from the chosen mode's curvature alone
    would claim a certainty the data do not have (law of total variance over the modes)."""
    best = min(c for c, _ in fits)
    w = np.array([math.exp(-(c - best) / (2.0 * s2)) for c, _ in fits])
    d = np.array([xi - x for _, xi in fits])
    return (d.T * w) @ d / float(w.sum())


def _radial_starts(problem: _Problem, comps, x0: np.ndarray, full) -> list[np.ndarray]:
    """Starts for the bracket's z (along the probe's boresight: the probe-DUT distance) from a
    scan over +-_RADIAL_SCAN_MM. The horn facing the board forms a standing wave (period half a
    wavelength, 2.5 mm at 60 GHz) whose phase follows that distance, and with the chain level
    free the mean level cannot tell the branches apart: the cost has two minima in every period
    (the distance and its mirror about the wave's phase) and a descent from the nominal rig can
    settle in the wrong one. Each local minimum of the
    scan within _CANDIDATE_CHI2 of the best is a start (the chain level solved in closed form at
    each step, so the scan costs one evaluation per step)."""
    names = [c[1] for c in comps]
    if "bracket_z_mm" not in names:
        return [x0]
    kz = names.index("bracket_z_mm")
    kc = names.index("chain_level_db") if "chain_level_db" in names else None
    ones = problem.whiten(np.ones_like(problem.measured))
    scan = []
    for z in np.arange(-_RADIAL_SCAN_MM, _RADIAL_SCAN_MM + 1e-9, _RADIAL_STEP_MM):
        x = x0.copy()
        x[kz] = z
        mean, _ = problem.readings(problem.tones(full(x)))
        r = problem.whiten(problem.measured - mean)
        if kc is not None:  # the level that fits best at this distance
            shift = float(ones @ r) / float(ones @ ones)
            x[kc] += shift
            r = r - shift * ones
        scan.append((float(r @ r), x))
    costs = [c for c, _ in scan]
    minima = [scan[i] for i in range(len(scan))
              if (i == 0 or costs[i] <= costs[i - 1]) and
              (i == len(scan) - 1 or costs[i] <= costs[i + 1])]
    best = min(costs)
    minima.sort(key=lambda m: m[0])
    starts = [x for c, x in minima if c - best < _CANDIDATE_CHI2][:_MAX_STARTS - 1]
    # and the minimum nearest the nominal rig: the scan ranks with the other parameters still
    # nominal, so the true branch can rank low
    nearest = min(minima, key=lambda m: abs(m[1][kz]))[1]
    if not any(np.array_equal(nearest, x) for x in starts):
        starts.append(nearest)
    return starts


def _unidentifiable(J: np.ndarray) -> list[int]:
    """Columns carried by a near-singular direction of the normalized J^T J (worst first)."""
    norms = np.linalg.norm(J, axis=0)
    dead = [k for k in range(J.shape[1]) if not norms[k] > 0]
    if dead:
        return dead
    Jn = J / norms
    w, V = np.linalg.eigh(Jn.T @ Jn)
    bad = []
    for i in np.argsort(w):
        if w[i] >= SINGULAR_EIGENVALUE:
            break
        bad.append(int(np.argmax(np.abs(V[:, i]))))
    return list(dict.fromkeys(bad))


def _load_runs(run_dirs: Sequence[str | Path], groups: tuple[str, ...]) -> list[MeasuredRun]:
    """The runs, refused unless they are of one rig and can carry the requested groups."""
    if not run_dirs:
        raise ScenarioError("<calibrate>", "runs", "no run directory given")
    runs = [load_measured_run(d) for d in run_dirs]
    fingerprint = rig_fingerprint(runs[0].scenario)
    for r in runs[1:]:
        other = rig_fingerprint(r.scenario)
        if other != fingerprint:
            raise ScenarioError(str(RunLayout(r.run_dir).scenario), "rig",
                                f"a different rig ({other}) than {runs[0].run_dir} "
                                f"({fingerprint}); calibrate runs of one rig together")
    if "dut_pattern_scale" in groups and any(r.scenario.rf.dut_pattern_file for r in runs):
        raise ScenarioError(str(RunLayout(runs[0].run_dir).scenario), "rf.dut_pattern_file",
                            "dut_pattern_scale scales the built-in DUT pattern's beamwidths; "
                            "a pattern file has none")
    return runs


def _fit_identifiable(problem: _Problem, comps, progress: Callable[[str], None] | None,
                      warnings: list[str]):
    """Fit, drop the worst unidentifiable component, fit again, until all are identifiable."""
    while True:
        if len(problem.measured) <= len(comps):
            raise ScenarioError("<calibrate>", "runs", f"{len(problem.measured)} measured points "
                                f"cannot determine {len(comps)} parameters")
        x, r, J, notes, fits = _fit(problem, comps, progress)
        bad = _unidentifiable(J)
        if not bad:
            warnings += notes
            return comps, x, r, J, fits
        drop = comps[bad[0]]
        warnings.append(f"{drop[1]} is not identifiable from these runs (near-singular J^T J): "
                        "kept nominal, not written to the profile")
        comps = [c for c in comps if c is not drop]
        if not comps:
            raise ScenarioError("<calibrate>", "params",
                                "no requested parameter is identifiable from these runs")


def _correlation_warnings(comps, corr: np.ndarray) -> list[str]:
    return [f"{comps[i][1]} and {comps[j][1]} are correlated {corr[i, j]:+.3f}: identified "
            "only jointly" for i in range(len(comps)) for j in range(i + 1, len(comps))
            if abs(corr[i, j]) > WARN_CORRELATION]


def calibrate_runs(run_dirs: Sequence[str | Path], *, groups: Sequence[str] = DEFAULT_GROUPS,
                   out: str | Path | None = None, write: bool = True,
                   progress: Callable[[str], None] | None = None) -> CalibrationResult:
    """Fit the as-built parameters ``groups`` to the runs and write the calibrated profile to
    ``out`` (default ``<first run>/calibrated_profile.toml``; ``write=False``: nothing is
    written). Every run is checked before anything is fitted or written."""
    groups = check_groups(groups)
    runs = _load_runs(run_dirs, groups)
    problem = _Problem(runs)
    warnings: list[str] = []
    before = problem.measured - problem.readings(problem.tones(problem.base))[0]
    comps, x, r, J, fits = _fit_identifiable(problem, _components(groups), progress, warnings)
    cov, s2 = posterior_covariance(r, J, fits, x)
    sd = np.sqrt(np.diag(cov))
    corr = cov / np.outer(sd, sd)
    warnings += _correlation_warnings(comps, corr)
    full = problem.base.copy()
    full[[c[0] for c in comps]] = x
    after = problem.measured - problem.readings(problem.tones(full))[0]
    fitted = {c[1]: (x[k], sd[k]) for k, c in enumerate(comps)}
    estimates = []
    for c in _components(groups):
        value, err = fitted.get(c[1], (problem.base[c[0]], math.nan))
        estimates.append(Estimate(c[1], c[2], c[3], float(value), float(err), c[1] in fitted))
    result = CalibrationResult(
        tuple(str(r.run_dir) for r in runs), groups, tuple(estimates),
        tuple(c[1] for c in comps), tuple(tuple(float(v) for v in row) for row in corr),
        AsBuilt.from_vector(full), len(problem.measured), s2, rms(before), rms(after),
        float(np.mean(np.abs(before))), float(np.mean(np.abs(after))), tuple(warnings),
        rig_fingerprint(runs[0].scenario))
    if not write:
        return result
    path = Path(out) if out is not None else runs[0].run_dir / PROFILE_NAME
    write_profile(result, path)
    return CalibrationResult(**{**result.__dict__, "profile_path": str(path)})


def write_profile(result: CalibrationResult, path: str | Path) -> Path:
    """The calibrated profile: a group goes into [as_built] when any of its components was
    identified (the others at their nominal value)."""
    import tomli_w

    identified = {e.name for e in result.estimates if e.identified}
    groups = [g for g in result.groups if any(n in identified for n in PARAMETER_GROUPS[g][0])]
    uncertainty = {e.name: e.std_error for e in result.estimates if e.identified}
    notes = list(result.warnings)
    doc = profile_document(result.as_built, groups, result.rig_fingerprint,
                           uncertainty=uncertainty, calibrated_from=result.runs,
                           created_utc=datetime.now(UTC).isoformat(timespec="seconds"),
                           notes=notes)
    return write_bytes_atomic(path, tomli_w.dumps(doc).encode("utf-8"))


def estimates_markdown(result: CalibrationResult) -> str:
    lines = ["| parameter | estimate | std error (1 sigma) | identified |", "|---|---|---|---|"]
    for e in result.estimates:
        err = "-" if math.isnan(e.std_error) else f"{e.std_error:.3f}"
        lines.append(f"| {e.name} | {e.value:+.3f} {e.unit} | {err} | "
                     f"{'yes' if e.identified else 'no'} |")
    return "\n".join(lines)
