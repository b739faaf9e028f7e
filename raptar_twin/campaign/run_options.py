"""What a campaign is asked to do: :class:`RunOptions`, also what ``meta.json`` records of it.

The options are plain values (no live objects), so the same frozen object that configures a run
is what provenance writes as the API invocation: one source, nothing copied by hand. Fields that
only change how a run is watched (``progress``, ``plots``) are not part of the record, so that a
run made with or without a progress bar records the same invocation.
"""

from __future__ import annotations

from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import Any

from raptar_twin.backends.addresses import TWIN

#: Field metadata of an option that does not go into the invocation record.
_NOT_RECORDED = {"recorded": False}


@dataclass(frozen=True)
class RunOptions:
    """How :func:`~raptar_twin.campaign.run.run_campaign` runs a scenario.

    ``out``: the run directory (None: ``runs/<scenario>-<UTC time>``); ``resume``: continue the
    run in ``out`` (its seed and day come from its meta.json). ``seed`` / ``day``: the twin's
    noise seed and as-built calibration draw; ``robot`` / ``analyzer``: backend addresses
    (``"twin"``, ``"franka://HOST"``, a VISA resource) when no bench is given. ``rrd``: write
    ``run.rrd`` (twin only); ``view``: stream to a live rerun viewer; ``serve_viewer``: serve
    the recording over the network (twin only). ``progress``: a progress bar (None: when
    someone watches); ``plots=False``: no report drawn (``report`` draws it later).
    """

    out: str | Path | None = None
    resume: bool = False
    seed: int = 0
    day: int = 0
    robot: str = TWIN
    analyzer: str = TWIN
    rrd: bool = True
    view: bool = False
    serve_viewer: bool = False
    progress: bool | None = field(default=None, metadata=_NOT_RECORDED)
    plots: bool = field(default=True, metadata=_NOT_RECORDED)

    def recorded_arguments(self) -> dict[str, Any]:
        """The options an invocation record names, in field order."""
        return {f.name: getattr(self, f.name) for f in fields(self)
                if f.metadata.get("recorded", True)}
