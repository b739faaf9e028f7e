"""Where every file of a run directory lives: the one home of the run directory's file names.

A run directory is the unit a user copies, resumes, reports and archives; its file names are a
contract with other tools (``status`` in another process, a lab's own scripts, ``xarray``). They
are named once here, and every module that reads or writes a run directory asks a
:class:`RunLayout` for the path instead of spelling the name.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import ClassVar


@dataclass(frozen=True)
class RunLayout:
    """The paths of one run directory's files (names as class constants, paths as properties)."""

    run_dir: Path

    JOURNAL: ClassVar[str] = "journal.jsonl"
    META: ClassVar[str] = "meta.json"
    SCENARIO: ClassVar[str] = "scenario.toml"
    SCAN_CSV: ClassVar[str] = "scan.csv"
    REFERENCE: ClassVar[str] = "reference.csv"
    METRICS: ClassVar[str] = "metrics.json"
    DATASET: ClassVar[str] = "run.nc"
    REPORT: ClassVar[str] = "report.md"
    RECORDING: ClassVar[str] = "run.rrd"
    PLOTS: ClassVar[str] = "plots"
    FIGURE_CACHE: ClassVar[str] = "figures.json"  # inside PLOTS
    FRAMES: ClassVar[str] = "frames.json"  # the DUT and probe frames the analysis reads
    REPLAY_CSV: ClassVar[str] = "replay.csv"
    REPLAY_JSON: ClassVar[str] = "replay.json"
    REPLAY_PLOT: ClassVar[str] = "plots/replay_residuals.png"

    def __post_init__(self) -> None:
        object.__setattr__(self, "run_dir", Path(self.run_dir))

    @property
    def journal(self) -> Path:
        return self.run_dir / self.JOURNAL

    @property
    def meta(self) -> Path:
        return self.run_dir / self.META

    @property
    def scenario(self) -> Path:
        return self.run_dir / self.SCENARIO

    @property
    def scan_csv(self) -> Path:
        return self.run_dir / self.SCAN_CSV

    @property
    def reference(self) -> Path:
        return self.run_dir / self.REFERENCE

    @property
    def metrics(self) -> Path:
        return self.run_dir / self.METRICS

    @property
    def dataset(self) -> Path:
        return self.run_dir / self.DATASET

    @property
    def report(self) -> Path:
        return self.run_dir / self.REPORT

    @property
    def recording(self) -> Path:
        return self.run_dir / self.RECORDING

    @property
    def plots(self) -> Path:
        return self.run_dir / self.PLOTS

    @property
    def figure_cache(self) -> Path:
        return self.plots / self.FIGURE_CACHE

    @property
    def frames(self) -> Path:
        return self.run_dir / self.FRAMES

    @property
    def replay_csv(self) -> Path:
        return self.run_dir / self.REPLAY_CSV

    @property
    def replay_json(self) -> Path:
        return self.run_dir / self.REPLAY_JSON

    @property
    def replay_plot(self) -> Path:
        return self.run_dir / self.REPLAY_PLOT
