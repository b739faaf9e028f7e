"""One plot of a report as a value: :class:`FigureSpec`, its figure function with every argument
it reads. The figure builders return specs; :mod:`.figure_cache` draws those whose inputs changed.
"""

from __future__ import annotations

import functools
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from matplotlib.figure import Figure

from raptar_twin.analysis.figure_canvas import FIGURE_DPI


@dataclass(frozen=True)
class FigureSpec:
    """One plot: its figure function with every argument it reads (the digest is taken of the
    function's name and those arguments, so nothing it reads can be left out of it)."""

    draw: functools.partial
    dpi: int = FIGURE_DPI

    @property
    def inputs(self) -> tuple:
        return (self.draw.func.__name__, self.draw.args, sorted(self.draw.keywords.items()))


def figure_spec(figure: Callable[..., Figure], *args: Any, dpi: int = FIGURE_DPI) -> FigureSpec:
    return FigureSpec(functools.partial(figure, *args), dpi)
