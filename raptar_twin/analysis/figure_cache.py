"""The figure cache of a run directory's plots (``plots/figures.json``).

Per plot file it records a digest of what the plot was drawn from (the data, the options, the
drawing code and matplotlib's version) and of the PNG written: a later report of the same run
directory draws only the plots whose inputs changed (or whose file is missing or was altered)
and keeps the others as they are.
"""

from __future__ import annotations

import functools
import hashlib
import json
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import matplotlib
import numpy as np

from raptar_twin.analysis.figure_canvas import save_png
from raptar_twin.analysis.figure_spec import FigureSpec
from raptar_twin.files import write_text_atomic
from raptar_twin.records import PointRecord
from raptar_twin.run_layout import RunLayout


def _canonical(value: Any) -> Any:
    """A JSON-able form of a figure input that changes whenever the value does."""
    if isinstance(value, PointRecord):
        return value.to_json()
    if isinstance(value, Mapping):
        return [[_canonical(k), _canonical(v)] for k, v in sorted(value.items(), key=repr)]
    if isinstance(value, (list, tuple)):
        return [_canonical(v) for v in value]
    if isinstance(value, np.ndarray):
        return [str(value.dtype), list(value.shape), hashlib.sha256(value.tobytes()).hexdigest()]
    if value is None or isinstance(value, (str, bool, int)):
        return value
    return repr(value)  # floats (exact), frozen dataclasses such as the metrics


@functools.lru_cache(maxsize=1)
def _drawing_code_digest() -> str:
    """The drawing code (the figure modules and the modules whose figures, cut helpers or power
    sums they use) and matplotlib's version: a change to either redraws every plot."""
    from raptar_twin.analysis import (
        beam_series,
        convergence,
        cuts,
        figure_canvas,
        map_figures,
        number_format,
        pattern_figures,
        polarization,
        report_figures,
    )

    h = hashlib.sha256(matplotlib.__version__.encode())
    for module in (figure_canvas, map_figures, pattern_figures, beam_series, number_format,
                   report_figures, cuts, convergence, polarization):
        h.update(Path(module.__file__).read_bytes())
    return h.hexdigest()


def _inputs_digest(spec: FigureSpec) -> str:
    payload = json.dumps([_drawing_code_digest(), spec.dpi, _canonical(spec.inputs)])
    return hashlib.sha256(payload.encode()).hexdigest()


def _read_manifest(plots: Path) -> dict:
    try:
        manifest = json.loads((plots / RunLayout.FIGURE_CACHE).read_text())
    except (OSError, ValueError):
        return {}  # none yet, or unreadable: every plot is drawn
    return manifest if isinstance(manifest, dict) else {}


def write_figures(plots: Path, specs: Mapping[str, FigureSpec]) -> list[Path]:
    """Save each plot whose inputs differ from the manifest's (or whose PNG is missing or not
    the one recorded); keep the rest; rewrite the manifest."""
    old = _read_manifest(plots)
    manifest: dict[str, dict[str, str]] = {}
    written = []
    for stem, spec in specs.items():
        path = plots / f"{stem}.png"
        inputs = _inputs_digest(spec)
        entry = old.get(path.name)
        png = _file_digest(path)
        if not (isinstance(entry, dict) and entry.get("inputs") == inputs
                and png is not None and entry.get("png") == png):
            save_png(spec.draw(), path, dpi=spec.dpi)
            png = _file_digest(path)
        manifest[path.name] = {"inputs": inputs, "png": png}
        written.append(path)
    write_text_atomic(plots / RunLayout.FIGURE_CACHE, json.dumps(manifest, indent=1,
                                                                 sort_keys=True))
    return written


def _file_digest(path: Path) -> str | None:
    try:
        return hashlib.sha256(path.read_bytes()).hexdigest()
    except OSError:
        return None
