"""raptar_twin: a MuJoCo digital twin and hardware-in-the-loop bench for a robotic mmWave
antenna-measurement cell, as a Python library (the ``raptar-twin`` CLI is a thin layer on it).

>>> import raptar_twin as rt
>>> scenario = rt.load_scenario("table4_8cm_20deg")   # a shipped scenario, or a path
>>> run = rt.run_campaign(scenario, out="runs/demo")  # on the built-in twin
>>> run.summary["mae_db"], run.figures()["maps"]       # metrics, a matplotlib Figure

Names are imported lazily: ``import raptar_twin`` loads neither MuJoCo nor OMPL.
"""

from __future__ import annotations

import importlib
from typing import Any

__version__ = "0.1.0"

_EXPORTS: dict[str, str] = {
    # scenarios
    "Scenario": "raptar_twin.scenario.spec",
    "load_scenario": "raptar_twin.scenario.loader",
    "parse_scenario": "raptar_twin.scenario.spec",
    "shipped_scenario_names": "raptar_twin.scenario.loader",
    "ScanPoint": "raptar_twin.scenario.grid",
    "scan_points": "raptar_twin.scenario.grid",
    # backends
    "Bench": "raptar_twin.backends.campaign_backends",
    "build_bench": "raptar_twin.backends.campaign_backends",
    "ScanObserver": "raptar_twin.backends.protocols",
    "ScanObserverBase": "raptar_twin.backends.protocols",
    # campaigns
    "plan": "raptar_twin.campaign.dry_run",
    "run_campaign": "raptar_twin.campaign.run",
    "open_run": "raptar_twin.campaign.run",
    "report_run": "raptar_twin.campaign.run",
    "RunResult": "raptar_twin.campaign.run",
    "RunOptions": "raptar_twin.campaign.run_options",
    "StopRequest": "raptar_twin.campaign.stop_request",
    "PointRecord": "raptar_twin.records",
    "run_preflight": "raptar_twin.campaign.preflight",
    "run_status": "raptar_twin.campaign.status",
    "resolve_station": "raptar_twin.campaign.station",
    # analysis
    "report_figures": "raptar_twin.analysis.report_figures",
    "beam_comparisons": "raptar_twin.analysis.beam_series",
    "repeat_scan_mae": "raptar_twin.analysis.metrics",
    "export_dataset": "raptar_twin.analysis.export",
    "load_reference_file": "raptar_twin.analysis.reference_files",
    "ReferenceFile": "raptar_twin.analysis.reference_files",
    "radius_convergence": "raptar_twin.analysis.convergence",
    "RadiusConvergence": "raptar_twin.analysis.convergence",
    # studies
    "run_selftest": "raptar_twin.studies.selftest",
    "run_sweep": "raptar_twin.studies.sweep",
    "SweepOptions": "raptar_twin.studies.sweep",
    "run_dwell_study": "raptar_twin.studies.dwell",
    "DwellStudyOptions": "raptar_twin.studies.dwell",
    "run_reproduce": "raptar_twin.studies.reproduce",
    "ReproduceOptions": "raptar_twin.studies.reproduce",
    "replay_run": "raptar_twin.studies.replay",
    "ReplayResult": "raptar_twin.studies.replay",
    "calibrate_runs": "raptar_twin.studies.calibrate",
    "CalibrationResult": "raptar_twin.studies.calibrate",
    "AsBuilt": "raptar_twin.scenario.as_built",
    "load_profile_file": "raptar_twin.scenario.as_built",
    "apply_profile_file": "raptar_twin.scenario.as_built",
    # errors
    "RaptarError": "raptar_twin.errors",
    "ScenarioError": "raptar_twin.errors",
    "PlanningFailure": "raptar_twin.errors",
    "RobotFault": "raptar_twin.errors",
    "SafetyViolation": "raptar_twin.errors",
    "InstrumentError": "raptar_twin.errors",
    "ScanStopped": "raptar_twin.errors",
}
__all__ = ["__version__", *sorted(_EXPORTS)]


def __getattr__(name: str) -> Any:
    module = _EXPORTS.get(name)
    if module is None:
        raise AttributeError(f"module 'raptar_twin' has no attribute {name!r}")
    value = getattr(importlib.import_module(module), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return __all__
