"""The seed-0 8 cm run's report is the same as the fixture made from it: text and figure data.

A refactor of the analysis, report or campaign layers must not change what a user reads. The
fixture holds the report's markdown (with the lines that name a time, a path or a software
version removed, since they differ per run by design) and, per figure, the data drawn on each
axes (line vertices, scatter offsets and colour arrays, images, texts, labels, limits), so the
comparison is of what is plotted, not of pixels a matplotlib upgrade may move.

Regenerate (only for an intended change): ``python tests/integration/test_report_golden.py``.
"""

from __future__ import annotations

import json
import re
import sys
from pathlib import Path

import numpy as np
import pytest

import raptar_twin as rt

GOLDEN = Path(__file__).resolve().parents[1] / "fixtures" / "golden"
SCENARIO = "table4_8cm_20deg"
# Report lines that differ between two runs of the same seed by design.
VOLATILE = re.compile(r"(UTC|utc|/tmp/|\d{4}-\d\d-\d\dT|wall|elapsed|git|version|host|python|"
                      r"seconds|_s\b| s\)|started|ended|run\.rrd|commit|::SOCKET|project\.)", re.I)
DIGITS = 9


def _round(values) -> list:
    array = np.ma.filled(np.ma.asarray(values, dtype=float), np.nan)
    return np.round(array, DIGITS).tolist()


def _collection(coll) -> dict:
    out: dict = {"type": type(coll).__name__}
    offsets = coll.get_offsets()
    if len(offsets):
        out["offsets"] = _round(offsets)
    array = coll.get_array()
    if array is not None:
        out["array"] = _round(array)
    paths = coll.get_paths()
    if paths and not len(offsets):
        out["paths"] = [_round(p.vertices) for p in paths[:400]]
    if array is not None or len(offsets):
        out["clim"] = _round(coll.get_clim()) if hasattr(coll, "get_clim") else None
    return out


def _axes(ax) -> dict:
    return {
        "title": ax.get_title(), "xlabel": ax.get_xlabel(), "ylabel": ax.get_ylabel(),
        "xlim": _round(ax.get_xlim()), "ylim": _round(ax.get_ylim()),
        "lines": [{"label": ln.get_label(), "xy": _round(ln.get_xydata())} for ln in ax.lines],
        "collections": [_collection(c) for c in ax.collections],
        "images": [{"data": _round(im.get_array()), "clim": _round(im.get_clim())}
                   for im in ax.images],
        "texts": [t.get_text() for t in ax.texts],
        "legend": ([t.get_text() for t in ax.get_legend().get_texts()]
                   if ax.get_legend() else None),
    }


def figure_data(fig) -> dict:
    return {"suptitle": fig._suptitle.get_text() if fig._suptitle else None,
            "axes": [_axes(ax) for ax in fig.axes]}


def _mask_wall_clock_columns(lines: list[str]) -> list[str]:
    """Planning times are wall-clock measurements: mask their table cells, keep the rest."""
    out, masked = [], ()
    for line in lines:
        cells = line.split("|")
        if not line.startswith("|"):
            masked = ()
        elif any("planning" in c for c in cells):
            masked = tuple(i for i, c in enumerate(cells) if "planning" in c)
        elif masked and not set(line) <= set("|-"):
            cells = ["*" if i in masked else c for i, c in enumerate(cells)]
        out.append("|".join(cells))
    return out


def _report_text(run_dir: Path) -> list[str]:
    text = (run_dir / "report.md").read_text()
    return _mask_wall_clock_columns([line for line in text.splitlines()
                                     if not VOLATILE.search(line)])


def _metrics(run_dir: Path) -> dict:
    """metrics.json without the wall-clock planning times (every other number is the seed's)."""
    def strip(node):
        if isinstance(node, dict):
            return {k: strip(v) for k, v in node.items() if not k.startswith("planning_")}
        if isinstance(node, list):
            return [strip(v) for v in node]
        return node
    return strip(json.loads((run_dir / "metrics.json").read_text()))


def _make(out: Path):
    return rt.run_campaign(rt.load_scenario(SCENARIO), out=out, seed=0, progress=False,
                           rrd=False)


@pytest.fixture(scope="module")
def golden_run(tmp_path_factory):
    return _make(tmp_path_factory.mktemp("golden") / "run")


def test_report_text_is_the_fixture(golden_run):
    want = (GOLDEN / "report_table4_8cm_seed0.md").read_text().splitlines()
    assert _report_text(golden_run.run_dir) == want


def test_metrics_are_the_fixture(golden_run):
    want = json.loads((GOLDEN / "metrics_table4_8cm_seed0.json").read_text())
    assert _metrics(golden_run.run_dir) == want


def test_figure_data_is_the_fixture(golden_run):
    want = json.loads((GOLDEN / "figures_table4_8cm_seed0.json").read_text())
    figures = golden_run.figures()
    got = {name: figure_data(fig) for name, fig in sorted(figures.items())}
    assert sorted(got) == sorted(want)
    for name in want:
        # Through JSON, so NaN and tuples compare as the fixture stores them.
        assert json.loads(json.dumps(got[name])) == want[name], name


if __name__ == "__main__":
    import tempfile

    with tempfile.TemporaryDirectory() as tmp:
        run = _make(Path(tmp) / "run")
        GOLDEN.mkdir(parents=True, exist_ok=True)
        (GOLDEN / "report_table4_8cm_seed0.md").write_text("\n".join(_report_text(run.run_dir))
                                                          + "\n")
        (GOLDEN / "metrics_table4_8cm_seed0.json").write_text(
            json.dumps(_metrics(run.run_dir), indent=2, sort_keys=True) + "\n")
        data = {name: figure_data(fig) for name, fig in sorted(run.figures().items())}
        (GOLDEN / "figures_table4_8cm_seed0.json").write_text(json.dumps(data, sort_keys=True)
                                                             + "\n")
        print("wrote", *sorted(p.name for p in GOLDEN.iterdir()), file=sys.stderr)
