"""Each sphere of a run as the cuts and the beam table read it: the effective records grouped
by radius and probe reading, and the measured and reference samples of the E- and H-plane.

The probe readings: the E-field along e_theta (every scan) and along e_phi (the second
polarization of a dual-polarization scan).
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass

from raptar_twin.analysis.cuts import BeamComparison, ShellSamples, compare_beams
from raptar_twin.analysis.figure_canvas import MEASURED_COLOUR, REFERENCE_COLOUR
from raptar_twin.analysis.metrics import Reference, resolve_reference
from raptar_twin.records import CO_POLARIZATION, POLARIZATIONS, PointRecord, latest_by_index

#: The probe readings the cuts name: e_theta (the co-polar one), e_phi.
CO_READING = CO_POLARIZATION
PHI_READING = next(p for p in POLARIZATIONS if p != CO_POLARIZATION)


def radius_groups(records: Sequence[PointRecord]) -> dict[float, list[PointRecord]]:
    groups: dict[float, list[PointRecord]] = {}
    for r in records:
        groups.setdefault(r.key[2], []).append(r)
    return dict(sorted(groups.items()))


def co_and_phi_groups(records: Sequence[PointRecord]
                      ) -> tuple[list[PointRecord], dict[float, list[PointRecord]]]:
    """The effective e_theta records (scan order) and the e_phi ones per radius (none for a
    single-polarization scan)."""
    latest = [r for _, r in sorted(latest_by_index(records).items())]
    phi = [r for _, r in sorted(latest_by_index(records, PHI_READING).items())]
    return latest, radius_groups(phi)


def samples(records: Sequence[PointRecord], values: Mapping[int, float]
            ) -> list[tuple[float, float, float]]:
    """(phi_deg, theta_deg, value) of the records that have a value."""
    return [(r.key[0], r.key[1], float(values[r.index])) for r in records if r.index in values]


def measured_by_index(records: Sequence[PointRecord]) -> dict[int, float]:
    return {r.index: float(r.power_dbm) for r in records if r.valid}  # type: ignore[arg-type]


def reference_of(records: Sequence[PointRecord], ref: Mapping[int, float] | None
                 ) -> dict[int, float]:
    return {r.index: ref[r.index] for r in records if ref and r.index in ref}


@dataclass(frozen=True)
class CutSeries:
    """The measured pattern or the reference of one sphere, as the cuts read it."""

    label: str
    colour: str
    style: str
    peak_db: float | None  # the largest value over both readings: the cuts' 0 dB
    e_plane: list[tuple[float, float, float]]
    h_plane: list[tuple[float, float, float]]


def cut_series(records: Sequence[PointRecord], ref: Mapping[int, float],
               phi_records: Sequence[PointRecord], phi_ref: Mapping[int, float] | None
               ) -> list[CutSeries]:
    """Measured and reference samples for the E-plane (the e_theta readings) and the H-plane
    (the e_phi readings when there are any: for a DUT polarized along phi = 0 the co-polar field
    lies along e_phi there; else the e_theta readings, its cross-polar component)."""
    out = []
    for label, colour, style, values, h_values in (
            ("measured", MEASURED_COLOUR, "o-", measured_by_index(records),
             measured_by_index(phi_records)),
            ("reference", REFERENCE_COLOUR, "--", reference_of(records, ref),
             reference_of(phi_records, phi_ref))):
        e = samples(records, values)
        h = samples(phi_records, h_values) if phi_records else e
        peak = max((v for _, _, v in (*e, *h)), default=None)
        out.append(CutSeries(label, colour, style, peak, e, h))
    return out


def beam_comparisons(records: Iterable[PointRecord], reference: Reference | None,
                     phi_reference: Mapping[int, float] | None = None
                     ) -> tuple[BeamComparison, ...]:
    """Per radius, the measured beam (valid points) against the reference's on the same
    points: peak direction and E-/H-plane -3 dB widths (see :mod:`raptar_twin.analysis.cuts`).
    A dual-polarization scan's H-plane comes from its e_phi readings, against
    ``phi_reference`` (by scan index)."""
    records = list(records)
    latest, phi_groups = co_and_phi_groups(records)
    ref = resolve_reference(latest, reference)
    shells = {}
    for radius, group in radius_groups(latest).items():
        cut = cut_series(group, ref, phi_groups.get(radius, []), phi_reference)
        measured, reference_series = cut
        other = radius in phi_groups
        shells[radius] = ShellSamples(measured.e_plane, reference_series.e_plane,
                                      measured.h_plane if other else (),
                                      reference_series.h_plane if other else ())
    return compare_beams(shells, PHI_READING)
