"""What a report compares a run's measured powers with: :class:`ReportReference`.

Either the twin's free-space reference (at the grid's commanded poses or at the executed ones) or
an external one loaded from a file. The pieces (the powers, where they come from, at which poses)
travel together, so no stage can pair an external file's powers with the twin's description.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any


@dataclass(frozen=True)
class ReportReference:
    """``powers_dbm``: an external reference's expected power by point key (phi, theta, radius;
    None: the twin's own reference); ``source``: the external file's description for run.nc and
    the report; ``at``: ``"commanded"`` (the grid's poses) or ``"executed"`` (those of the journaled joints;
    the twin's reference only)."""

    powers_dbm: Mapping[tuple[float, float, float], float] | None = None
    source: Mapping[str, Any] | None = None
    at: str = "commanded"

    @property
    def external(self) -> bool:
        return self.powers_dbm is not None
