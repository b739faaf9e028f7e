"""Injected faults: the scenario's ``[faults]`` fired on the twin's backends to rehearse a lab day.

:class:`FaultInjector` is a scan observer. Before a point is attempted it arms that point's
faults on the devices that will meet them: a reflex or a lost link on the twin robot (its next
motion), a stall on the virtual PXA's socket (its next reply), a garbled trace (its next trace
answer), a silent, dropped or drifting DUT (its next sweep sequence; a drift ends on the first
attempt at its stretch's end). The scan controller then meets them as it would in the lab, and
its recovery, the journal and resume do the rest.

Each fault fires once per run, on the first attempt at its point: a point the journal already
holds a record for (a retry, or a point retried after resume) is not hit again, so a resumed
run finishes instead of failing at the same point forever.
"""

from __future__ import annotations

from collections.abc import Iterable
from typing import Any

import numpy as np

from raptar_twin.backends.protocols import ScanObserverBase
from raptar_twin.records import PointRecord
from raptar_twin.scenario.grid import ScanPoint
from raptar_twin.scenario.faults_spec import FaultSpec

#: Seed stream of the random reflexes (the twin's robot and analyzer use streams 1 and 2).
REFLEX_STREAM = 3


class FaultInjector(ScanObserverBase):
    """Arms ``spec``'s faults per point; ``robot`` is a TwinRobot, ``emulator`` a VirtualPXA and
    ``server`` its AnalyzerServer (each None when that part of the bench is real hardware)."""

    def __init__(self, spec: FaultSpec, seed: int, *, robot: Any = None, emulator: Any = None,
                 server: Any = None) -> None:
        self.spec, self.seed = spec, seed
        self.robot, self.emulator, self.server = robot, emulator, server
        self._attempted: set[int] = set()
        #: (point index, kind) of every fault armed in this process, in order.
        self.armed: list[tuple[int, str]] = []

    def replay(self, records: Iterable[PointRecord]) -> None:
        """Points a resumed run already attempted: their faults have fired."""
        self._attempted.update(r.index for r in records)

    def on_point(self, record: PointRecord, motion: Any) -> None:
        self._attempted.add(record.index)

    def faults_at(self, index: int) -> list[str]:
        """The kinds of fault planned at point ``index``."""
        spec = self.spec
        kinds = [kind for kind, at in (("lost_link", spec.lost_link_at), ("reflex", spec.reflex_at),
                                       ("analyzer_stall", spec.analyzer_stall_at),
                                       ("garbled_trace", spec.garbled_trace_at),
                                       ("dut_off", spec.dut_off_at),
                                       ("dut_drop", spec.dut_drop_at),
                                       ("dut_drift", spec.dut_drift_points[:1]),
                                       ("dut_drift_end", spec.dut_drift_points[1:]))
                 if index in at]
        if "reflex" not in kinds and spec.reflex_probability > 0.0:
            draw = np.random.default_rng([self.seed, REFLEX_STREAM, index]).random()
            if draw < spec.reflex_probability:
                kinds.append("reflex")
        return kinds

    def on_point_start(self, point: ScanPoint) -> None:
        if point.index in self._attempted:
            return
        self._attempted.add(point.index)
        for kind in self.faults_at(point.index):
            self._arm(kind, point.index)
            self.armed.append((point.index, kind))

    def _arm(self, kind: str, index: int) -> None:
        tag = f"(injected at point {index})"
        spec = self.spec
        if kind == "reflex":
            self.robot.inject_fault("reflex", f"joint reflex {tag}", spec.reflex_recovery_s)
        elif kind == "lost_link":
            self.robot.inject_fault("lost_link", f"robot link lost {tag}")
        elif kind == "analyzer_stall":
            self.server.stall_next_reply(spec.analyzer_stall_s)
        elif kind == "garbled_trace":
            self.emulator.inject_trace_fault("garbage", count=1)
        elif kind == "dut_off":
            self.emulator.silence_dut(spec.dut_off_s)
        elif kind == "dut_drop":
            self.emulator.faults.drop_dut(spec.dut_drop_db, spec.dut_drop_s)
        elif kind == "dut_drift":
            self.emulator.faults.drift_dut(spec.dut_drift_db_per_s)
        elif kind == "dut_drift_end":
            self.emulator.faults.drift_dut(None)
