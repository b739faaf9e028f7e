"""Pattern files: plain CSV, CST farfield ASCII export, HFSS far-field report CSV.

All three map onto :class:`TablePattern` (theta from +z, phi from +x, gain in dBi). Conventions:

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

A file whose antenna frame differs from the convention above must be rotated before import.
Errors name the file and line (ScenarioError), as for any other input file.
"""

from __future__ import annotations

import csv
import os
import re
import tempfile
from pathlib import Path

import numpy as np

from raptar_twin.errors import ScenarioError, unknown_choice
from raptar_twin.rf.patterns import TablePattern

PATTERN_FORMATS = ("csv", "cst", "hfss")
CSV_HEADER = ("theta_deg", "phi_deg", "gain_dbi")
_FREQ_UNITS_HZ = {"hz": 1.0, "khz": 1e3, "mhz": 1e6, "ghz": 1e9, "thz": 1e12}


def _atomic_write(path: str | Path, text: str) -> None:
    path = Path(path)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "w", encoding="utf-8", newline="") as fh:
            fh.write(text)
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise


def _table(path, theta, phi, gain, name: str) -> TablePattern:
    try:
        return TablePattern.from_samples(theta, phi, gain, name=name)
    except ValueError as exc:
        raise ScenarioError(str(path), "pattern", str(exc)) from None


def _float(path, line_no: int, text: str, what: str) -> float:
    try:
        return float(text)
    except ValueError:
        raise ScenarioError(str(path), f"line {line_no}", f"{what} is not a number: {text!r}") from None


# --- project CSV ---------------------------------------------------------------------------------
def write_pattern_csv(path: str | Path, pattern: TablePattern) -> None:
    t, p, g = pattern.samples()
    rows = [",".join(CSV_HEADER)] + [f"{a:.9g},{b:.9g},{c:.9g}" for a, b, c in zip(t, p, g)]
    _atomic_write(path, "\n".join(rows) + "\n")


def read_pattern_csv(path: str | Path) -> TablePattern:
    with open(path, encoding="utf-8", newline="") as fh:
        reader = csv.reader(fh)
        header = next(reader, None)
        if header is None or tuple(h.strip() for h in header) != CSV_HEADER:
            raise ScenarioError(str(path), "line 1", f"header must be {','.join(CSV_HEADER)}, got {header!r}")
        cols: list[list[float]] = [[], [], []]
        for line_no, row in enumerate(reader, start=2):
            if not row or not "".join(row).strip():
                continue
            if len(row) != 3:
                raise ScenarioError(str(path), f"line {line_no}", f"expected 3 columns, got {len(row)}")
            for col, text, what in zip(cols, row, CSV_HEADER):
                col.append(_float(path, line_no, text, what))
    return _table(path, *cols, name=Path(path).stem)


# --- CST farfield ASCII ----------------------------------------------------------------------------
_CST_HEADER = re.compile(r"^\s*Theta\s*\[deg\.\]\s*Phi\s*\[deg\.\]\s*(Abs\([^)]*\))\s*\[\s*([^\]]*?)\s*\]", re.I)


def write_cst_farfield(path: str | Path, pattern: TablePattern, quantity: str = "Gain") -> None:
    """Write the three-column subset (theta, phi, Abs(quantity) in dBi) of CST's ASCII export."""
    t, p, g = pattern.samples()
    head = f"{'Theta [deg.]':<16}{'Phi   [deg.]':<16}{f'Abs({quantity})[dBi   ]':<24}"
    lines = [head, "-" * len(head)]
    lines += [f"{a:16.3f}{b:16.3f}{c:24.6e}" for a, b, c in zip(t, p, g)]
    _atomic_write(path, "\n".join(lines) + "\n")


def read_cst_farfield(path: str | Path) -> TablePattern:
    with open(path, encoding="utf-8", errors="replace") as fh:
        lines = fh.read().splitlines()
    if not lines:
        raise ScenarioError(str(path), "line 1", "empty file")
    m = _CST_HEADER.match(lines[0])
    if m is None:
        raise ScenarioError(str(path), "line 1", "not a CST farfield ASCII header "
                            "(expected 'Theta [deg.]  Phi [deg.]  Abs(...)[dBi]')")
    if m.group(2).strip().lower() != "dbi":
        raise ScenarioError(str(path), "line 1", f"column 3 {m.group(1)} is in [{m.group(2)}], need [dBi] "
                            "(export the farfield with the dB scaling)")
    cols: list[list[float]] = [[], [], []]
    for line_no, line in enumerate(lines[1:], start=2):
        s = line.strip()
        if not s or set(s) <= {"-"}:
            continue
        parts = s.split()
        if len(parts) < 3:
            raise ScenarioError(str(path), f"line {line_no}", f"expected >= 3 columns, got {len(parts)}")
        for col, text, what in zip(cols, parts[:3], ("theta", "phi", m.group(1))):
            col.append(_float(path, line_no, text, what))
    return _table(path, *cols, name=Path(path).stem)


# --- HFSS far-field report CSV -------------------------------------------------------------------
def write_hfss_csv(path: str | Path, pattern: TablePattern, freq_hz: float | None = None,
                   quantity: str = "dB(GainTotal)") -> None:
    t, p, g = pattern.samples()
    header = (['"Freq [GHz]"'] if freq_hz is not None else []) + ['"Phi [deg]"', '"Theta [deg]"', f'"{quantity} []"']
    rows = [",".join(header)]
    for a, b, c in zip(t, p, g):
        vals = ([f"{freq_hz / 1e9:.9g}"] if freq_hz is not None else []) + [f"{b:.9g}", f"{a:.9g}", f"{c:.12g}"]
        rows.append(",".join(vals))
    _atomic_write(path, "\n".join(rows) + "\n")


def read_hfss_csv(path: str | Path, freq_hz: float | None = None) -> TablePattern:
    with open(path, encoding="utf-8-sig", newline="") as fh:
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
    arr = np.asarray(data, dtype=float).reshape(-1, len(header))
    if "freq" in idx:
        freqs = np.unique(arr[:, idx["freq"]]) * freq_scale
        if freqs.size > 1 and freq_hz is None:
            raise ScenarioError(str(path), "Freq", f"{freqs.size} frequencies in the file; pass freq_hz to pick one")
        pick = freqs[np.argmin(np.abs(freqs - freq_hz))] if freq_hz is not None else freqs[0]
        arr = arr[np.isclose(arr[:, idx["freq"]] * freq_scale, pick)]
    return _table(path, arr[:, idx["theta"]], arr[:, idx["phi"]], arr[:, idx["gain"]], name=Path(path).stem)


# --- dispatch -------------------------------------------------------------------------------------
def detect_pattern_format(path: str | Path) -> str:
    with open(path, encoding="utf-8-sig", errors="replace") as fh:
        first = fh.readline()
    if _CST_HEADER.match(first):
        return "cst"
    if first.strip().replace(" ", "") == ",".join(CSV_HEADER):
        return "csv"
    if '"' in first and re.search(r"theta\s*\[", first, re.I):
        return "hfss"
    raise ScenarioError(str(path), "line 1", "unrecognized pattern file; supported formats: "
                        "csv (theta_deg,phi_deg,gain_dbi), cst (farfield ASCII), hfss (report CSV)")


def load_pattern(path: str | Path, fmt: str = "auto", freq_hz: float | None = None) -> TablePattern:
    """Read a pattern file; ``fmt`` is one of "auto", "csv", "cst", "hfss"."""
    if not Path(path).is_file():
        raise ScenarioError(str(path), "pattern", "file not found")
    if fmt == "auto":
        fmt = detect_pattern_format(path)
    if fmt == "csv":
        return read_pattern_csv(path)
    if fmt == "cst":
        return read_cst_farfield(path)
    if fmt == "hfss":
        return read_hfss_csv(path, freq_hz)
    raise ScenarioError(str(path), "format", unknown_choice("pattern format", fmt, PATTERN_FORMATS + ("auto",)))
