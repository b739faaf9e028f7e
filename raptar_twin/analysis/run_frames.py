"""The frames a run's analysis needs, recorded when the run is made (``frames.json``).

The DUT's pose in the nominal cell and the nominal cell's probe pose at each journaled joint
configuration: what the twin's reference is computed from. With them on file, a report of a
finished run reads them instead of compiling the MuJoCo cell again. The record names the
scenario it was made for; a record of another scenario, or one that lacks the joints of a
journal record (a run resumed since), is not used (the caller rebuilds it).
"""

from __future__ import annotations

import json
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field

import numpy as np

from raptar_twin.errors import ScenarioError
from raptar_twin.files import write_json_atomic
from raptar_twin.input_files import read_input_bytes
from raptar_twin.records import PointRecord
from raptar_twin.run_layout import RunLayout

FRAMES_VERSION = 1
#: One probe pose per journaled joint configuration: ~1 kB each, 100,000 points at most.
MAX_FRAMES_BYTES = 256 << 20


def joints_key(q_rad: Iterable[float]) -> tuple[float, ...]:
    """A journaled joint configuration as a dictionary key (the exact floats)."""
    return tuple(float(q) for q in q_rad)


@dataclass(frozen=True)
class RunFrames:
    """The nominal cell's DUT pose and its probe pose at each journaled joint configuration."""

    scenario_hash: str
    dut_pose: np.ndarray  # T_world_dut, 4x4
    probe_at_joints: Mapping[tuple[float, ...], np.ndarray] = field(default_factory=dict)

    def covers(self, scenario_hash: str, records: Iterable[PointRecord]) -> bool:
        """Made for this scenario, with the probe pose of every record's joints."""
        return scenario_hash == self.scenario_hash and all(
            joints_key(r.q_rad) in self.probe_at_joints for r in records if r.q_rad is not None)

    def probe_pose(self, q_rad: Iterable[float]) -> np.ndarray:
        """T_world_probe of the nominal cell at the journaled joints ``q_rad``."""
        return self.probe_at_joints[joints_key(q_rad)].copy()

    def to_json_dict(self) -> dict:
        return {"version": FRAMES_VERSION, "scenario_hash": self.scenario_hash,
                "dut_pose": self.dut_pose.tolist(),
                "probe_at_joints": [{"q_rad": list(q), "probe_pose": T.tolist()}
                                    for q, T in self.probe_at_joints.items()]}

    @classmethod
    def from_json_dict(cls, data: Mapping) -> RunFrames:
        poses = {joints_key(e["q_rad"]): np.array(e["probe_pose"], dtype=float)
                 for e in data["probe_at_joints"]}
        return cls(str(data["scenario_hash"]), np.array(data["dut_pose"], dtype=float), poses)


def read_run_frames(layout: RunLayout) -> RunFrames | None:
    """The run's recorded frames; None when there is no record or it cannot be read (a run
    made before they were recorded, or a damaged file): the caller rebuilds them."""
    try:
        data = json.loads(read_input_bytes(layout.frames, MAX_FRAMES_BYTES,
                                           what="frames record").decode("utf-8"))
        if data.get("version") != FRAMES_VERSION:
            return None
        return RunFrames.from_json_dict(data)
    except (OSError, ValueError, TypeError, KeyError, AttributeError, ScenarioError):
        return None


def write_run_frames(layout: RunLayout, frames: RunFrames) -> None:
    write_json_atomic(layout.frames, frames.to_json_dict())
