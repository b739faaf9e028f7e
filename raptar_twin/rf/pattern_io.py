"""Pattern files: plain CSV, CST farfield ASCII export, HFSS far-field report CSV and ``.ffd``.

All four map onto :class:`TablePattern` (theta from +z, phi from +x, gain in dBi). Conventions:

* CSV (this project): header ``theta_deg,phi_deg,gain_dbi``; one row per grid node.
* CST "Export > Farfield as ASCII" (.txt/.ffe-like table): a header line with
  ``Theta [deg.]  Phi [deg.]  Abs(<quantity>)[dBi ] ...``, a dashed rule, then whitespace-separated
  rows. Columns 1-3 are theta, phi and the total gain/directivity in dBi (CST's ``Abs(Dir.)``,
  ``Abs(Gain)`` or ``Abs(Realized Gain)``); further columns (components, phases, axial ratio) are
  ignored. CST's theta -180..180 / phi 0..180 layout is folded onto theta 0..180, phi 0..360.
* HFSS far-field report "Export > .csv": quoted header such as
  ``"Freq [GHz]","Phi [deg]","Theta [deg]","dB(RealizedGainTotal) []"``; column order is free, the
  Freq column is optional (with several frequencies ``freq_hz`` selects the nearest one), the gain
  column must be a dB(...Gain...) or dB(...Dir...) quantity.
* HFSS far-field data ``.ffd``: ``theta_start theta_stop theta_count``, ``phi_start phi_stop
  phi_count``, ``Frequencies N``, then per frequency a ``Frequency f_hz`` line and
  theta_count x phi_count rows (theta outer, phi inner) of ``Re(rE_theta) Im(rE_theta)
  Re(rE_phi) Im(rE_phi)`` in volts, peak phasors for HFSS's 1 W incident power. The gain is
  ``2 pi (|rE_theta|^2 + |rE_phi|^2) / (eta0 P_in)`` (realized gain; P_in = ``incident_power_w``).

Every reader refuses a non-finite number and a direction listed twice as written (a folded
duplicate, e.g. CST's theta -10 / phi 0 against theta 10 / phi 180, is one direction and must
agree within ``DUPLICATE_TOLERANCE_DB``). A file whose antenna frame differs from the convention above must be rotated before import.
Errors name the file and line (ScenarioError), as for any other input file.
"""

from __future__ import annotations

import csv
import io
import re
from pathlib import Path

import numpy as np

from raptar_twin.errors import PatternError, ScenarioError, unknown_choice
from raptar_twin.files import write_text_atomic
from raptar_twin.input_files import check_input_file, read_input_bytes
from raptar_twin.rf.patterns import TablePattern

PATTERN_FORMATS = ("csv", "cst", "hfss", "ffd")
CSV_HEADER = ("theta_deg", "phi_deg", "gain_dbi")
_FREQ_UNITS_HZ = {"hz": 1.0, "khz": 1e3, "mhz": 1e6, "ghz": 1e9, "thz": 1e12}
#: Free-space wave impedance (ohm), for the .ffd fields' gain.
ETA0_OHM = 376.730313668
FFD_SUFFIX = ".ffd"
# How close (relative) a grid's last angle must be to pi/2, pi or 2 pi to look like radians.
RADIAN_END_TOLERANCE = 0.01

#: The largest pattern file read (a 0.1 deg CST export of the whole sphere is ~500 MB; the
#: 1 deg one this tool's patterns need, 6 MB); a FIFO or a device is refused before reading.
MAX_PATTERN_BYTES = 256 << 20
#: What format detection reads of a file.
_HEAD_BYTES = 4096


def _text(path, encoding: str, errors: str = "strict") -> str:
    """The whole pattern file as text (a regular file, bounded; not that encoding: refused)."""
    data = read_input_bytes(path, MAX_PATTERN_BYTES, field="pattern", what="pattern file")
    try:
        return data.decode(encoding, errors)
    except UnicodeDecodeError as exc:
        raise ScenarioError(str(path), "pattern", f"not {encoding.upper()} text: {exc.reason} "
                            f"at byte {exc.start}") from None


def _head_text(path) -> str:
    """The first lines of a pattern file, for detecting its format."""
    data = read_input_bytes(path, _HEAD_BYTES, field="pattern", what="pattern file", head=True)
    return data.decode("utf-8-sig", errors="replace")


def _table(path, theta, phi, gain, name: str) -> TablePattern:
    _has_rows(path, theta)
    try:
        return TablePattern.from_samples(theta, phi, gain, name=name)
    except ValueError as exc:
        raise ScenarioError(str(path), "pattern", str(exc)) from None


def _has_rows(path, rows) -> None:
    if len(rows) == 0:
        raise ScenarioError(str(path), "line 2", "no data rows after the header")


def _float(path, line_no: int, text: str, what: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise ScenarioError(str(path), f"line {line_no}", f"{what} is not a number: {text!r}") from None
    if not np.isfinite(value):
        raise ScenarioError(str(path), f"line {line_no}", f"{what} must be finite, got {text!r}")
    return value


def _unique_directions(path, theta, phi, line_nos) -> None:
    """Refuse a (theta, phi) pair written twice: an export lists each direction once."""
    seen: dict[tuple[float, float], int] = {}
    for t, p, line_no in zip(theta, phi, line_nos):
        first = seen.setdefault((float(t), float(p)), line_no)
        if first != line_no:
            raise ScenarioError(str(path), f"line {line_no}", f"direction theta={t:g}, phi={p:g} "
                                f"deg already given on line {first}")


# --- project CSV ---------------------------------------------------------------------------------
def write_pattern_csv(path: str | Path, pattern: TablePattern) -> None:
    t, p, g = pattern.samples()
    rows = [",".join(CSV_HEADER)] + [f"{a:.9g},{b:.9g},{c:.9g}" for a, b, c in zip(t, p, g)]
    write_text_atomic(path, "\n".join(rows) + "\n")


def read_pattern_csv(path: str | Path) -> TablePattern:
    with io.StringIO(_text(path, "utf-8"), newline="") as fh:
        reader = csv.reader(fh)
        header = next(reader, None)
        if header is None or tuple(h.strip() for h in header) != CSV_HEADER:
            raise ScenarioError(str(path), "line 1", f"header must be {','.join(CSV_HEADER)}, got {header!r}")
        cols: list[list[float]] = [[], [], []]
        lines: list[int] = []
        for line_no, row in enumerate(reader, start=2):
            if not row or not "".join(row).strip():
                continue
            if len(row) != 3:
                raise ScenarioError(str(path), f"line {line_no}", f"expected 3 columns, got {len(row)}")
            for col, text, what in zip(cols, row, CSV_HEADER):
                col.append(_float(path, line_no, text, what))
            lines.append(line_no)
    _unique_directions(path, cols[0], cols[1], lines)
    return _table(path, *cols, name=Path(path).stem)


# --- CST farfield ASCII ----------------------------------------------------------------------------
_CST_HEADER = re.compile(r"^\s*Theta\s*\[deg\.\]\s*Phi\s*\[deg\.\]\s*(Abs\([^)]*\))\s*\[\s*([^\]]*?)\s*\]", re.I)


def write_cst_farfield(path: str | Path, pattern: TablePattern, quantity: str = "Gain",
                       unit: str = "dBi") -> None:
    """Write the three-column subset (theta, phi, Abs(quantity) in ``unit``: dBi, or dB for a
    relative pattern normalized to its peak) of CST's ASCII export."""
    t, p, g = pattern.samples()
    head = f"{'Theta [deg.]':<16}{'Phi   [deg.]':<16}{f'Abs({quantity})[{unit:<6}]':<24}"
    lines = [head, "-" * len(head)]
    lines += [f"{a:16.3f}{b:16.3f}{c:24.6e}" for a, b, c in zip(t, p, g)]
    write_text_atomic(path, "\n".join(lines) + "\n")


def read_cst_farfield(path: str | Path) -> TablePattern:
    lines = _text(path, "utf-8", errors="replace").splitlines()
    if not lines:
        raise ScenarioError(str(path), "line 1", "empty file")
    m = _CST_HEADER.match(lines[0])
    if m is None:
        raise ScenarioError(str(path), "line 1", "not a CST farfield ASCII header "
                            "(expected 'Theta [deg.]  Phi [deg.]  Abs(...)[dBi]')")
    # dB: a relative pattern (0 dB at its peak), read as gain relative to 0 dBi.
    if m.group(2).strip().lower() not in ("dbi", "db"):
        raise ScenarioError(str(path), "line 1", f"column 3 {m.group(1)} is in [{m.group(2)}], need [dBi] "
                            "or [dB] (export the farfield with the dB scaling)")
    cols: list[list[float]] = [[], [], []]
    rows: list[int] = []
    for line_no, line in enumerate(lines[1:], start=2):
        s = line.strip()
        if not s or set(s) <= {"-"}:
            continue
        parts = s.split()
        if len(parts) < 3:
            raise ScenarioError(str(path), f"line {line_no}", f"expected >= 3 columns, got {len(parts)}")
        for col, text, what in zip(cols, parts[:3], ("theta", "phi", m.group(1))):
            col.append(_float(path, line_no, text, what))
        rows.append(line_no)
    _unique_directions(path, cols[0], cols[1], rows)
    _refuse_radians(path, cols[0], cols[1])
    return _table(path, *cols, name=Path(path).stem)


def _refuse_radians(path, theta, phi) -> None:
    """Refuse angles that look like radians under a [deg.] header (a script's conversion, a
    unit setting): every angle within +-2 pi and the grid ending where a radian grid ends (the
    largest theta at pi/2 or pi, or the largest phi at pi, 2 pi or 2 pi less one step). Read
    as degrees such a table is a pattern squeezed into a few degrees around boresight."""
    t, p = np.abs(np.asarray(theta, float)), np.abs(np.asarray(phi, float))
    if t.size == 0 or max(t.max(), p.max()) > 2.0 * np.pi * (1.0 + RADIAN_END_TOLERANCE):
        return
    steps = np.diff(np.unique(p))
    phi_ends = [np.pi, 2.0 * np.pi] + ([2.0 * np.pi - steps.max()] if steps.size else [])
    ends = [(t.max(), e) for e in (np.pi / 2.0, np.pi)] + [(p.max(), e) for e in phi_ends]
    if np.unique(t).size >= 3 and any(abs(v - e) <= RADIAN_END_TOLERANCE * e for v, e in ends):
        raise ScenarioError(str(path), "line 1", f"the angles look like radians (theta up to "
                            f"{t.max():.4g}, phi up to {p.max():.4g}) under a [deg.] header; "
                            "export the farfield with angles in degrees")


# --- HFSS far-field report CSV -------------------------------------------------------------------
def write_hfss_csv(path: str | Path, pattern: TablePattern, freq_hz: float | None = None,
                   quantity: str = "dB(GainTotal)") -> None:
    t, p, g = pattern.samples()
    header = (['"Freq [GHz]"'] if freq_hz is not None else []) + ['"Phi [deg]"', '"Theta [deg]"', f'"{quantity} []"']
    rows = [",".join(header)]
    for a, b, c in zip(t, p, g):
        vals = ([f"{freq_hz / 1e9:.9g}"] if freq_hz is not None else []) + [f"{b:.9g}", f"{a:.9g}", f"{c:.12g}"]
        rows.append(",".join(vals))
    write_text_atomic(path, "\n".join(rows) + "\n")


def read_hfss_csv(path: str | Path, freq_hz: float | None = None) -> TablePattern:
    with io.StringIO(_text(path, "utf-8-sig"), newline="") as fh:
        rows = [r for r in csv.reader(fh) if r and "".join(r).strip()]
    if not rows:
        raise ScenarioError(str(path), "line 1", "empty file")
    header = [h.strip() for h in rows[0]]
    idx: dict[str, int] = {}
    freq_scale = 1.0
    for i, h in enumerate(header):
        low = h.lower().replace(" ", "")
        if low.startswith("theta["):
            if low != "theta[deg]":
                raise ScenarioError(str(path), "line 1", f"column {h!r}: theta must be in [deg]")
            idx["theta"] = i
        elif low.startswith("phi["):
            if low != "phi[deg]":
                raise ScenarioError(str(path), "line 1", f"column {h!r}: phi must be in [deg]")
            idx["phi"] = i
        elif low.startswith("freq["):
            unit = low[5:].rstrip("]")
            if unit not in _FREQ_UNITS_HZ:
                raise ScenarioError(str(path), "line 1", unknown_choice("frequency unit", unit, _FREQ_UNITS_HZ))
            idx["freq"], freq_scale = i, _FREQ_UNITS_HZ[unit]
        elif re.match(r"^db\(.*(gain|dir).*\)", low):
            idx["gain"] = i
    for need in ("theta", "phi", "gain"):
        if need not in idx:
            raise ScenarioError(str(path), "line 1", f"no {need} column in header {header!r} "
                                "(need 'Theta [deg]', 'Phi [deg]' and a dB(...Gain...) column)")
    data = []
    for line_no, row in enumerate(rows[1:], start=2):
        if len(row) != len(header):
            raise ScenarioError(str(path), f"line {line_no}", f"expected {len(header)} columns, got {len(row)}")
        data.append([_float(path, line_no, row[i].strip(), header[i]) for i in range(len(header))])
    _has_rows(path, data)  # the frequency pick below needs at least one row
    arr = np.asarray(data, dtype=float).reshape(-1, len(header))
    # Numbered as the row checks above number them (blank lines skipped).
    line_nos = np.arange(2, 2 + arr.shape[0])
    if "freq" in idx:
        freqs = np.unique(arr[:, idx["freq"]]) * freq_scale
        if freqs.size > 1 and freq_hz is None:
            raise ScenarioError(str(path), "Freq", f"{freqs.size} frequencies in the file; pass freq_hz to pick one")
        pick = freqs[np.argmin(np.abs(freqs - freq_hz))] if freq_hz is not None else freqs[0]
        keep = np.isclose(arr[:, idx["freq"]] * freq_scale, pick)
        arr, line_nos = arr[keep], line_nos[keep]
    _unique_directions(path, arr[:, idx["theta"]], arr[:, idx["phi"]], line_nos.tolist())
    return _table(path, arr[:, idx["theta"]], arr[:, idx["phi"]], arr[:, idx["gain"]], name=Path(path).stem)


# --- HFSS far-field data (.ffd) --------------------------------------------------------------------
def _uniform_axis(values: np.ndarray, what: str) -> tuple[float, float, int]:
    if values.size > 1 and not np.allclose(np.diff(values), values[1] - values[0], atol=1e-9):
        raise PatternError(f"an .ffd file needs uniformly spaced {what} values")
    return float(values[0]), float(values[-1]), int(values.size)


def write_hfss_ffd(path: str | Path, pattern: TablePattern, freq_hz: float,
                   incident_power_w: float = 1.0) -> None:
    """Write ``pattern`` as HFSS far-field data: the field of an x-polarized antenna (its E
    along the x axis projected onto the wavefront, split into e_theta and e_phi) with
    ``|rE|^2 = G eta0 P_in / (2 pi)``, so :func:`read_hfss_ffd` gives the gain back."""
    t0, t1, nt = _uniform_axis(pattern.theta_deg, "theta")
    p0, p1, n_p = _uniform_axis(pattern.phi_deg, "phi")
    T, P = np.meshgrid(np.radians(pattern.theta_deg), np.radians(pattern.phi_deg), indexing="ij")
    amplitude = np.sqrt(10.0 ** (pattern.gain_dbi_grid / 10.0) * ETA0_OHM * incident_power_w
                        / (2.0 * np.pi))
    # x projected onto the wavefront: components cos(theta) cos(phi) along e_theta, -sin(phi)
    # along e_phi; along +-x that projection vanishes and the field is put on e_theta.
    e_t, e_p = np.cos(T) * np.cos(P), -np.sin(P)
    norm = np.hypot(e_t, e_p)
    degenerate = norm < 1e-9
    e_t = np.where(degenerate, 1.0, e_t / np.where(degenerate, 1.0, norm))
    e_p = np.where(degenerate, 0.0, e_p / np.where(degenerate, 1.0, norm))
    lines = [f"{t0:.9g} {t1:.9g} {nt}", f"{p0:.9g} {p1:.9g} {n_p}", "Frequencies 1",
             f"Frequency {freq_hz:.12g}"]
    lines += [f"{a:.12e} 0 {b:.12e} 0" for a, b in zip((amplitude * e_t).ravel(),
                                                      (amplitude * e_p).ravel())]
    write_text_atomic(path, "\n".join(lines) + "\n")


def _ffd_axis(path, lines: list[str], line_no: int, what: str) -> np.ndarray:
    parts = lines[line_no - 1].split() if line_no <= len(lines) else []
    if len(parts) != 3:
        raise ScenarioError(str(path), f"line {line_no}", f"expected '{what}_start {what}_stop "
                            f"{what}_count' (the .ffd header), got {' '.join(parts)!r}")
    start, stop = (_float(path, line_no, text, f"{what} bound") for text in parts[:2])
    count = _float(path, line_no, parts[2], f"{what} count")
    if count != int(count) or count < 1 or count > 100_000:
        raise ScenarioError(str(path), f"line {line_no}", f"{what} count must be a whole number "
                            f"in 1..100000, got {parts[2]!r}")
    return np.linspace(start, stop, int(count))


def read_hfss_ffd(path: str | Path, freq_hz: float | None = None,
                  incident_power_w: float = 1.0) -> TablePattern:
    """Realized gain (dBi) from HFSS far-field data; with several frequencies ``freq_hz``
    selects the nearest one."""
    lines = _text(path, "utf-8", errors="replace").splitlines()
    theta = _ffd_axis(path, lines, 1, "theta")
    phi = _ffd_axis(path, lines, 2, "phi")
    head = lines[2].split() if len(lines) > 2 else []
    if len(head) != 2 or head[0].lower() != "frequencies" or not head[1].isdigit() \
            or int(head[1]) < 1:
        raise ScenarioError(str(path), "line 3", f"expected 'Frequencies N', got {' '.join(head)!r}")
    n_freq, n_dir = int(head[1]), theta.size * phi.size
    blocks: list[tuple[float, int]] = []  # (frequency Hz, line number of its 'Frequency' line)
    line_no = 4
    for _ in range(n_freq):
        parts = lines[line_no - 1].split() if line_no <= len(lines) else []
        if len(parts) != 2 or parts[0].lower() != "frequency":
            raise ScenarioError(str(path), f"line {line_no}", "expected 'Frequency f' "
                                f"({len(blocks) + 1} of {n_freq}), got {' '.join(parts)!r}")
        blocks.append((_float(path, line_no, parts[1], "frequency"), line_no))
        line_no += 1 + n_dir
    if freq_hz is None and n_freq > 1:
        raise ScenarioError(str(path), "Frequency", f"{n_freq} frequencies in the file; pass "
                            "freq_hz to pick one")
    _, at = min(blocks, key=lambda b: abs(b[0] - freq_hz)) if freq_hz is not None else blocks[0]
    power = np.empty(n_dir)
    for k in range(n_dir):
        no = at + 1 + k
        parts = lines[no - 1].split() if no <= len(lines) else []
        if len(parts) != 4:
            raise ScenarioError(str(path), f"line {no}", "expected 4 columns Re(rE_theta) "
                                f"Im(rE_theta) Re(rE_phi) Im(rE_phi), got {len(parts)} "
                                f"({theta.size} x {phi.size} directions per frequency)")
        re_t, im_t, re_p, im_p = (_float(path, no, text, "field") for text in parts)
        power[k] = re_t * re_t + im_t * im_t + re_p * re_p + im_p * im_p
    if not np.all(power > 0):
        k = int(np.argmin(power > 0))
        raise ScenarioError(str(path), f"line {at + 1 + k}", "zero field: the gain in dB is "
                            "undefined there")
    gain = 10.0 * np.log10(2.0 * np.pi * power / (ETA0_OHM * incident_power_w))
    T, P = np.meshgrid(theta, phi, indexing="ij")
    _unique_directions(path, T.ravel(), P.ravel(), range(at + 1, at + 1 + n_dir))
    return _table(path, T.ravel(), P.ravel(), gain, name=Path(path).stem)


# --- dispatch -------------------------------------------------------------------------------------
def _looks_like_ffd(path: str | Path) -> bool:
    with io.StringIO(_head_text(path)) as fh:
        head = [fh.readline().split() for _ in range(3)]
    return (len(head[0]) == 3 and len(head[1]) == 3 and len(head[2]) == 2
            and head[2][0].lower() == "frequencies")


def detect_pattern_format(path: str | Path) -> str:
    with io.StringIO(_head_text(path)) as fh:
        first = fh.readline()
    if _CST_HEADER.match(first):
        return "cst"
    if first.strip().replace(" ", "") == ",".join(CSV_HEADER):
        return "csv"
    if '"' in first and re.search(r"theta\s*\[", first, re.I):
        return "hfss"
    if Path(path).suffix.lower() == FFD_SUFFIX or _looks_like_ffd(path):
        return "ffd"
    raise ScenarioError(str(path), "line 1", "unrecognized pattern file; supported formats: "
                        "csv (theta_deg,phi_deg,gain_dbi), cst (farfield ASCII), hfss (report CSV), "
                        "ffd (HFSS far-field data)")


def load_pattern(path: str | Path, fmt: str = "auto", freq_hz: float | None = None) -> TablePattern:
    """Read a pattern file; ``fmt`` is one of "auto", "csv", "cst", "hfss", "ffd"."""
    check_input_file(path, field="pattern", what="pattern file")  # a FIFO never opens
    if fmt == "auto":
        fmt = detect_pattern_format(path)
    if fmt == "csv":
        return read_pattern_csv(path)
    if fmt == "cst":
        return read_cst_farfield(path)
    if fmt == "hfss":
        return read_hfss_csv(path, freq_hz)
    if fmt == "ffd":
        return read_hfss_ffd(path, freq_hz)
    raise ScenarioError(str(path), "format", unknown_choice("pattern format", fmt, PATTERN_FORMATS + ("auto",)))
