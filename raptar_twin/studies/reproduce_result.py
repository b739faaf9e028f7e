"""What ``reproduce`` found: the configurations under both profiles, the targets, the held-out
test, and the JSON form of all of it (``reproduce.json``)."""

from __future__ import annotations

from dataclasses import asdict, dataclass
from typing import Any

from raptar_twin.studies.fidelity import (
    FIGURE_ROLES,
    PAPER,
    PAPER_DAY_TO_DAY_DB,
    PAPER_REPEATABILITY_DB,
    ConfigResult,
    HeldOutTest,
    Target,
)


@dataclass(frozen=True)
class ReproduceResult:
    automated: dict[str, ConfigResult]
    manual: dict[str, ConfigResult]
    targets: tuple[Target, ...]
    settings: dict[str, Any]
    held_out: HeldOutTest | None = None

    def to_json_dict(self) -> dict[str, Any]:
        def cr(c: ConfigResult) -> dict[str, Any]:
            d = asdict(c)
            d["runs"] = [{k: v for k, v in r.items()} for r in c.runs]
            d["per_draw"] = [{k: v for k, v in asdict(p).items() if k != "runs"}
                             for p in c.per_draw]
            return d

        held = None
        if self.held_out is not None:
            held = asdict(self.held_out) | {"beats_baseline": self.held_out.beats_baseline}
            held["splits"] = [asdict(sp) | {"twin_better": sp.twin_better}
                              for sp in self.held_out.splits]
        return {"settings": self.settings,
                "automated": {k: cr(v) for k, v in self.automated.items()},
                "manual": {k: cr(v) for k, v in self.manual.items()},
                "targets": [asdict(t) for t in self.targets],
                "held_out": held,
                "roles": {k: {"role": r, "why": w} for k, (r, w) in FIGURE_ROLES.items()},
                "paper": {k: asdict(v) for k, v in PAPER.items()},
                "paper_table_v": {"repeatability_db": PAPER_REPEATABILITY_DB,
                                  "day_to_day_db": PAPER_DAY_TO_DAY_DB}}
