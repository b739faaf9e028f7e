"""A study's plot as a PNG file, written through the package's one atomic writer."""

from __future__ import annotations

import io
from pathlib import Path

from raptar_twin.files import write_bytes_atomic


def save_figure(fig, path: Path, dpi: int = 110) -> Path:
    """Render ``fig`` to PNG bytes and write them atomically to ``path`` (mode from the umask).

    Rendered to memory first: ``savefig`` on the path itself would leave a half-written PNG
    where a reader may look, and would bypass the writer's fsync."""
    png = io.BytesIO()
    fig.savefig(png, format="png", dpi=dpi)
    return write_bytes_atomic(path, png.getvalue())
