"""The tie point in the report: its drift over the run, as a figure and a section.

A run with ``[health] tie_every_points`` journals a :class:`~raptar_twin.records.TieRecord` for
every reading of its tie point. ``plots/tie_drift.png`` draws each tie's drift from the
reference (the first good tie) against lab time, with the ``tie_drift_db_max`` band: a good tie
inside it, a bad one outside (or without a valid reading) marked with how many measurements it
re-queued. The "Tie point" section tabulates the same. A run without ties has neither.
"""

from __future__ import annotations

from collections.abc import Sequence

from matplotlib.figure import Figure

from raptar_twin.analysis.figure_canvas import new_figure
from raptar_twin.analysis.number_format import fmt_num
from raptar_twin.analysis.report_sections import md_escape
from raptar_twin.records import TieRecord

TIE_PLOT = "tie_drift.png"
_GOOD, _BAD = "#2ca02c", "#d62728"


def tie_drift_figure(ties: Sequence[TieRecord], drift_db_max: float | None) -> Figure:
    """Drift of each tie from the reference (dB) against lab time (min)."""
    fig = new_figure(7.0, 3.8)
    ax = fig.add_subplot()
    good = [t for t in ties if t.good and t.drift_db is not None]
    reference = [t for t in ties if t.good and t.drift_db is None]
    bad = [t for t in ties if not t.good]
    if drift_db_max is not None:
        ax.axhspan(-drift_db_max, drift_db_max, color=_GOOD, alpha=0.10,
                   label=f"tie_drift_db_max \u00b1{drift_db_max:g} dB")
    ax.axhline(0.0, color="k", lw=0.8)
    marked = [t for t in ties if t.drift_db is not None]
    line = sorted(marked + reference, key=lambda t: t.lab_time_s)
    ax.plot([t.lab_time_s / 60 for t in line], [t.drift_db or 0.0 for t in line], color="0.6",
            lw=0.8, zorder=1)
    ax.scatter([t.lab_time_s / 60 for t in reference], [0.0] * len(reference), marker="s",
               color="k", zorder=3, label="reference tie")
    ax.scatter([t.lab_time_s / 60 for t in good], [t.drift_db for t in good], color=_GOOD,
               zorder=3, label="good tie")
    low = min([-(drift_db_max or 1.0)] + [t.drift_db for t in marked])
    bad_y = [low if t.drift_db is None else t.drift_db for t in bad]
    ax.scatter([t.lab_time_s / 60 for t in bad], bad_y, marker="X", s=70, color=_BAD, zorder=4,
               label="bad tie (re-queued)")
    for t, y in zip(bad, bad_y):
        ax.annotate(f"{len(t.requeued)} re-queued" if t.drift_db is not None
                    else f"no reading: {len(t.requeued)} re-queued",
                    (t.lab_time_s / 60, y), textcoords="offset points", xytext=(6, -12),
                    fontsize=8, color=_BAD)
    ax.set_xlabel("lab time (min)")
    ax.set_ylabel("tie drift from reference (dB)")
    ax.set_ylim(low * 1.3 - 0.2, max([drift_db_max or 1.0] + [t.drift_db for t in marked]) * 1.3)
    ax.set_title(f"Tie point (phi {ties[0].phi_deg:g}, theta {ties[0].theta_deg:g} deg, "
                 f"r {ties[0].radius_m:g} m): {len(ties)} ties, {len(bad)} bad", fontsize=10)
    ax.legend(fontsize=8, loc="best")
    fig.tight_layout()
    return fig


def tie_section(ties: Sequence[TieRecord], drift_db_max: float | None) -> list[str]:
    """The report's "Tie point" section (none without ties)."""
    if not ties:
        return []
    bad = [t for t in ties if not t.good]
    requeued = sum(len(t.requeued) for t in ties)
    limit = "" if drift_db_max is None else f" (limit +-{drift_db_max:g} dB)"
    lines = ["", "## Tie point", "",
             f"{len(ties)} readings of the tie point (phi {ties[0].phi_deg:g}, theta "
             f"{ties[0].theta_deg:g} deg, r {ties[0].radius_m:g} m){limit}; {len(bad)} bad, "
             f"{requeued} measurements re-queued and measured again. Drift is from the first "
             f"good tie; see `plots/{TIE_PLOT}`.", "",
             "| tie | lab time (s) | P_rx (dBm) | drift (dB) | good | re-queued | why |",
             "|---|---|---|---|---|---|---|"]
    for t in ties:
        lines.append(f"| {t.number} | {fmt_num(t.lab_time_s)} | {fmt_num(t.power_dbm, 2)} | "
                     f"{fmt_num(t.drift_db, 2)} | {'yes' if t.good else 'no'} | "
                     f"{len(t.requeued)} | {md_escape(t.reason or '')} |")
    return lines
