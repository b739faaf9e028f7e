"""The canvas every report figure is drawn on: a headless Agg figure at the report's dpi, saved
as PNG through the one file writer, and the axes helpers the maps share.

Pure and headless: matplotlib ``Figure`` objects on the Agg canvas directly (no pyplot, no
global backend switch), so it runs in CI and never opens a window.
"""

from __future__ import annotations

import io
import math
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from raptar_twin.files import write_bytes_atomic
from raptar_twin.records import PointRecord

#: Status colours (colour-blind-safe-ish: green / orange / red / purple).
STATUS_COLOURS: dict[str, str] = {"measured": "#2ca02c", "invalid": "#ff7f0e",
                                  "unreachable": "#d62728", "fault": "#9467bd"}
MEASURED_COLOUR = "#1f77b4"
REFERENCE_COLOUR = "#d62728"
#: The 3-D view maps this many dB below the peak to its centre; the cuts show about as much.
DYNAMIC_RANGE_DB = 30.0
#: A map labels at most this many of its sampled angles per axis.
MAX_ANGLE_TICKS = 10
FIGURE_DPI = 150


def new_figure(width_in: float, height_in: float, layout: str | None = None) -> Figure:
    fig = Figure(figsize=(width_in, height_in), dpi=FIGURE_DPI, layout=layout)
    FigureCanvasAgg(fig)
    return fig


def save_png(fig: Figure, path: Path, dpi: int = FIGURE_DPI) -> Path:
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=dpi)
    return write_bytes_atomic(path, buf.getvalue())


def no_data(ax: Any, text: str) -> None:
    ax.text(0.5, 0.5, text, ha="center", va="center", transform=ax.transAxes)
    ax.set_xticks([])
    ax.set_yticks([])


def grid_array(records: Sequence[PointRecord], value_by_index: Mapping[int, float]
               ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    phis = sorted({r.key[0] for r in records})
    thetas = sorted({r.key[1] for r in records})
    z = np.full((len(thetas), len(phis)), np.nan)
    ti = {t: i for i, t in enumerate(thetas)}
    pi = {p: i for i, p in enumerate(phis)}
    for r in records:
        if r.index in value_by_index:
            z[ti[r.key[1]], pi[r.key[0]]] = value_by_index[r.index]
    return np.array(phis), np.array(thetas), z


def sampled_limits(ax: Any, phis: np.ndarray, thetas: np.ndarray) -> None:
    """Axes from the first to the last sampled angle (a mesh's edge cells would otherwise
    widen them by half a step, e.g. to theta = -10 deg)."""
    if len(phis) > 1:
        ax.set_xlim(float(phis[0]), float(phis[-1]))
        ax.set_xticks(phis[::math.ceil(len(phis) / MAX_ANGLE_TICKS)])
    if len(thetas) > 1:
        ax.set_ylim(float(thetas[0]), float(thetas[-1]))
        ax.set_yticks(thetas[::math.ceil(len(thetas) / MAX_ANGLE_TICKS)])
