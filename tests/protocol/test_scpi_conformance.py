"""docs/scpi.md is the contract: every row is exercised on the virtual PXA in every spelling its
header allows, and the driver sends exactly the commands the table marks as the driver's.

The spellings are derived here from the manual notation (independently of the emulator's own
header compiler), so a row the emulator does not implement, a spelling it refuses, or a command
it has that the table does not list fails.
"""

from __future__ import annotations

import itertools
import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest

from raptar_twin.backends.clock import SimClock
from raptar_twin.backends.pxa.driver import PxaAnalyzer
from raptar_twin.backends.pxa.emulator import StaticPoseSource, VirtualPXA
from raptar_twin.backends.pxa.scpi import AnalyzerSettings, ConvergedDwell
from raptar_twin.rf import RfConfig, build_rf_model

from .conftest import TCP_TIMEOUT_S, probe_on_boresight

DOC = Path(__file__).resolve().parents[2] / "docs" / "scpi.md"
FORMS = ("set/query", "query", "set", "event")
# Center 60.5 GHz, span 20 MHz, 1001 points (20 kHz per point), tone visible, one sequence done.
SETUP = [":INIT:CONT 0", ":SENS:FEED EMIX", ":SENS:MIX:BAND V", ":SENS:FREQ:CENT 60.5 GHz",
         ":SENS:FREQ:SPAN 20 MHz", ":SENS:BAND:RES 1 MHz", ":SENS:BAND:VID 1 MHz",
         ":SENS:SWE:POIN 1001", ":DISP:WIND:TRAC:Y:RLEV -10", ":INIT:IMM", "*OPC?"]


@dataclass(frozen=True)
class Row:
    header: str
    form: str
    suffixes: tuple[int, int]
    example: str
    reply: str
    driver: str

    def __str__(self) -> str:
        return self.header


def _cells(line: str) -> list[str]:
    """Cells of a GFM table row: split on unescaped '|', then unescape; code spans unwrapped."""
    cells = re.split(r"(?<!\\)\|", line.strip()[1:-1])
    return [c.strip().replace("\\|", "|").strip("`") for c in cells]


def _suffixes(text: str) -> tuple[int, int]:
    if not text:
        return (1, 1)
    low, _, high = text.partition("..")
    return (int(low), int(high or low))


def load_rows(path: Path = DOC) -> list[Row]:
    lines = path.read_text(encoding="utf-8").splitlines()
    start = lines.index("## Commands")
    header_line = next(i for i in range(start, len(lines)) if lines[i].startswith("| header"))
    names = _cells(lines[header_line])
    assert names == ["header", "form", "suffix", "parameters (units)", "example", "reply", "emulator",
                     "driver", "source"], names
    rows = []
    for line in lines[header_line + 2:]:
        if not line.startswith("|"):
            break
        c = dict(zip(names, _cells(line)))
        assert len(_cells(line)) == len(names), line
        assert c["form"] in FORMS, line
        assert c["source"], f"{c['header']}: no source"
        rows.append(Row(c["header"], c["form"], _suffixes(c["suffix"]), c["example"], c["reply"], c["driver"]))
    return rows


ROWS = load_rows()
_NODE = re.compile(r"(\[?):([A-Za-z|]+)(<n>)?\]?")


def _nodes(header: str) -> list[tuple[bool, list[str], bool]]:
    """'[:SENSe]:BANDwidth|BWIDth' -> [(optional, keywords, has suffix), ...]; the whole header
    must be consumed."""
    nodes = [(bool(m.group(1)), m.group(2).split("|"), bool(m.group(3))) for m in _NODE.finditer(header)]
    assert "".join(m.group(0) for m in _NODE.finditer(header)) == header, f"bad notation {header!r}"
    return nodes


def _forms(keyword: str) -> list[str]:
    """Long form and short form (the capitals) of a manual keyword."""
    return sorted({keyword.upper(), "".join(ch for ch in keyword if ch.isupper() or ch.isdigit())})


def spellings(row: Row) -> list[str]:
    """Every spelling the notation allows: optional nodes present or not, each alias in long and
    short form, a suffix absent (when 1 is valid), lowest and highest."""
    if row.header.startswith("*"):
        return [row.header]
    low, high = row.suffixes
    choices = []
    for optional, keywords, suffix in _nodes(row.header):
        forms = [f for k in keywords for f in _forms(k)]
        if suffix:
            forms = [f + s for f in forms for s in ([""] if low == 1 else []) + sorted({str(low), str(high)})]
        forms = [":" + f for f in forms]
        choices.append([""] + forms if optional else forms)
    return ["".join(p) for p in itertools.product(*choices)]


def near_misses(row: Row) -> list[tuple[str, int]]:
    """Spellings that must be refused: a keyword one letter longer than its short form but not
    the long form (-113), and a suffix just beyond the range (-114)."""
    if row.header.startswith("*"):
        return [(row.header + "X", -113)]
    nodes = _nodes(row.header)
    full = [keywords[0].upper() for _, keywords, _ in nodes]
    bad = []
    for i, (_, keywords, suffix) in enumerate(nodes):
        for k in keywords:
            long, short = k.upper(), "".join(ch for ch in k if ch.isupper())
            if len(long) > len(short) + 1:
                bad.append((":" + ":".join(full[:i] + [long[: len(short) + 1]] + full[i + 1:]), -113))
        if suffix:
            bad.append((":" + ":".join(full[:i] + [full[i] + str(row.suffixes[1] + 1)] + full[i + 1:]), -114))
    return bad


@pytest.fixture(scope="module")
def model():
    return build_rf_model(RfConfig())


def fresh(model) -> VirtualPXA:
    e = VirtualPXA(model, StaticPoseSource(*probe_on_boresight(0.05)), SimClock(), np.random.default_rng(0),
                   noise=False)
    for command in SETUP:
        e.handle(command)
    assert list(e.errors) == []
    return e


def _drain(e: VirtualPXA) -> list[str]:
    errors = list(e.errors)
    e.errors.clear()
    return errors


def test_the_table_is_complete_and_matches_the_emulator(model):
    e = fresh(model)
    implemented = {c.header: c for c in e.commands}
    documented = {r.header: r for r in ROWS}
    assert len(documented) == len(ROWS), "a header is listed twice"
    assert sorted(set(documented) - set(implemented)) == [], "rows the emulator does not implement"
    assert sorted(set(implemented) - set(documented)) == [], "emulator commands missing from docs/scpi.md"
    for header, row in documented.items():
        assert implemented[header].suffixes == row.suffixes, header
        assert implemented[header].form == row.form, header


@pytest.mark.parametrize("row", ROWS, ids=str)
def test_every_spelling_of_every_row(model, row):
    names = spellings(row)
    assert names, row
    for spelling in names + [names[-1].lower()]:
        e = fresh(model)
        resolved = [c.header for c in e.commands_for(spelling)]
        assert resolved == [row.header], f"{spelling!r} resolves to {resolved}"
        if row.form in ("set/query", "set", "event"):
            command = f"{spelling} {row.example}".strip()
            assert e.handle(command) is None, command
            assert _drain(e) == [], command
        if row.form in ("set/query", "query"):
            command = f"{spelling}? {row.example}".strip() if row.form == "query" else f"{spelling}?"
            reply = e.handle(command)
            assert reply is not None, command
            assert re.fullmatch(row.reply, reply.decode()), f"{command!r} answered {reply[:80]!r}"
            assert _drain(e) == [], command
        if row.form == "query":  # a query-only header used as a command is refused
            e.handle(f"{spelling} {row.example or '1'}")
            assert _drain(e), f"{spelling} accepted as a command"
        if row.form in ("set", "event"):  # ... and a command-only header as a query
            assert e.handle(f"{spelling}? {row.example}".strip()) is None
            assert _drain(e) == ['-113,"Undefined header"'], f"{spelling}? accepted as a query"


@pytest.mark.parametrize("row", ROWS, ids=str)
def test_near_miss_spellings_are_refused(model, row):
    e = fresh(model)
    for spelling, code in near_misses(row):
        assert e.commands_for(spelling) == [] or code == -114, spelling
        e.handle(f"{spelling}? {row.example}".strip() if "query" in row.form else f"{spelling} {row.example}")
        errors = _drain(e)
        assert len(errors) == 1 and errors[0].startswith(f"{code},"), (spelling, errors)


def test_a_header_without_a_leading_colon_continues_the_path(model):
    e = fresh(model)
    assert e.handle(":SENS:FREQ:CENT 60.4 GHz;SPAN 10 MHz;:BAND:RES 300 kHz;VID 100 kHz") is None
    replies = e.handle(":FREQ:CENT?;SPAN?;*IDN?;:BWID?;BWID:VID?").decode().split(";")
    assert replies[:2] == ["+6.04000000000000E+010", "+1.00000000000000E+007"]
    assert replies[2].startswith("Keysight") and replies[3:] == ["+3.00000000000000E+005", "+1.00000000000000E+005"]
    e.handle(":CALC:MARK2:MAX;X?")  # relative to :CALC:MARK2
    assert _drain(e) == []
    e.handle(":FREQ:CENT 60.5 GHz;FREQ:SPAN 1 MHz")  # :FREQ:FREQ:SPAN does not exist
    e.handle(":BAND 1 MHz;VID 1 MHz")  # the path is the header as sent: ':BAND' leaves it at the root
    assert _drain(e) == ['-113,"Undefined header"'] * 2


def _driver_rows() -> dict[str, Row]:
    return {r.driver: r for r in ROWS if r.driver}


def test_driver_spellings_resolve_to_their_rows(model):
    e = fresh(model)
    for spelling, row in _driver_rows().items():
        assert [c.header for c in e.commands_for(spelling)] == [row.header], spelling
        assert spelling in spellings(row) or spelling.upper() in [s.upper() for s in spellings(row)], spelling


def test_the_driver_sends_exactly_the_documented_driver_commands(bench_quiet):
    """Over pyvisa-py and the socket: identify, configure, read back and acquire (fixed and
    converged dwell) in both trace formats and both power sources, and the marker placed at fc."""
    b = bench_quiet
    sent: list[str] = []

    def record(command: str, response: str | None) -> None:
        sent.append(command)

    b.pxa.observer = record
    b.pxa.identify()
    for fmt, source in (("ASC", "trace"), ("REAL,32", "marker")):
        settings = AnalyzerSettings(data_format=fmt, power_from=source)
        b.pxa.configure(settings)
        assert b.pxa.read_settings() == settings
        b.pxa.acquire(1.0, b.clock)
        b.pxa.acquire_converged(ConvergedDwell(min_s=0.5, max_s=1.0), b.clock)
    with PxaAnalyzer(b.server.resource_string, timeout_s=TCP_TIMEOUT_S, power_extraction="center",
                     observer=record) as centered:
        centered.configure(AnalyzerSettings(power_from="marker"))
        a = centered.acquire(1.0, b.clock)
        assert a.freq_hz == pytest.approx(AnalyzerSettings().center_hz)
        assert centered.pop_errors() == []
    assert b.pxa.pop_errors() == []
    used = {command.split(" ", 1)[0].rstrip("?") for command in sent}
    assert used == set(_driver_rows()), (sorted(used - set(_driver_rows())), sorted(set(_driver_rows()) - used))
