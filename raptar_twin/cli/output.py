"""What the ``raptar-twin`` commands print: numbers, durations, JSON lines, progress bars.

Results go to stdout (``--json``: one JSON object as the last line); progress and notes go to
stderr, so a pipe reading the results never sees them.
"""

from __future__ import annotations

import json
import sys


def emit_json(obj: dict) -> None:
    print(json.dumps(obj, sort_keys=False))


def fmt_value(value) -> str:
    if isinstance(value, float):
        return f"{value:.3f}"
    return "-" if value is None else str(value)


def print_table(rows: dict) -> None:
    """``key  value`` lines, keys right-aligned, numbers as :func:`fmt_value` gives them (the
    same for ``run`` and ``plan``; ``--json`` keeps the full precision)."""
    for key, value in rows.items():
        print(f"  {key:>20}  {fmt_value(value)}")


def fmt_duration(seconds: float | None) -> str:
    if seconds is None:
        return "-"
    minutes, secs = divmod(int(round(seconds)), 60)
    hours, minutes = divmod(minutes, 60)
    return f"{hours}h{minutes:02d}m" if hours else f"{minutes}m{secs:02d}s"


def announce(line: str) -> None:
    print(line, file=sys.stderr, flush=True)


def progress_callback(desc: str, quiet: bool):
    """A ``progress(done, total)`` callback on one tqdm bar, and the bar (to close)."""
    from raptar_twin.campaign.observers import ProgressBar

    bar = ProgressBar(0, desc=desc, enabled=False if quiet else None)
    return bar.step_to, bar
