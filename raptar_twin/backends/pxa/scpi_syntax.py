"""SCPI program syntax as the virtual PXA reads it: header notation, numbers, enumerations.

Headers are written in manual notation (``[:SENSe]:BANDwidth|BWIDth[:RESolution]``): long or
short forms, case-insensitive, optional nodes, aliases, a numeric suffix (``MARKer<n>``).
:func:`compile_header` turns one into the anchored regex the command table matches. The
argument parsers raise :class:`ScpiError` with the code the instrument queues (-104 data type,
-109 missing parameter, -222 out of range, -224 illegal value).
"""

from __future__ import annotations

import re
from collections.abc import Callable

from raptar_twin.backends.pxa.scpi import parse_bool


class ScpiError(Exception):
    """An SCPI error to queue (``<code>,"<message>"``): the instrument's answer, not a bug."""

    def __init__(self, code: int, message: str) -> None:
        super().__init__(f'{code},"{message}"')
        self.code, self.message = code, message


def undefined_header() -> ScpiError:
    return ScpiError(-113, "Undefined header")


def missing_parameter() -> ScpiError:
    return ScpiError(-109, "Missing parameter")


def illegal_value() -> ScpiError:
    return ScpiError(-224, "Illegal parameter value")


SUFFIX = "<n>"  # a node that takes a numeric suffix ('MARKer<n>': MARK, MARK1 .. MARKER12)


def _keyword_forms(keyword: str) -> set[str]:
    """'FREQuency' -> {'FREQUENCY', 'FREQ'}: the long form and the short form (its capitals)."""
    return {keyword.upper(), "".join(ch for ch in keyword if ch.isupper() or ch.isdigit())}


def _node_regex(node: str) -> str:
    """'BANDwidth|BWIDth' -> (?:BANDWIDTH|BWIDTH|BAND|BWID); a trailing '<n>' takes a numeric
    suffix (captured)."""
    suffix = node.endswith(SUFFIX)
    node = node.removesuffix(SUFFIX)
    alts = sorted(set().union(*(_keyword_forms(k) for k in node.split("|"))), key=len, reverse=True)
    rx = "(?:" + "|".join(re.escape(a) for a in alts) + ")"
    return rx + r"(\d*)" if suffix else rx


def compile_header(pattern: str) -> re.Pattern[str]:
    """Compile a manual-style header like '[:SENSe]:DETector:TRACe<n>' to an anchored regex."""
    if pattern.startswith("*"):
        return re.compile("^" + re.escape(pattern.upper()) + "$")
    pieces = []
    for optional, node in re.findall(r"(\[?):([A-Za-z|<>]+)\]?", pattern):
        piece = ":" + _node_regex(node)
        pieces.append(f"(?:{piece})?" if optional else piece)
    return re.compile("^" + "".join(pieces) + "$")


_NUMBER = re.compile(r"^([+-]?(?:\d+\.?\d*|\.\d+)(?:[eE][+-]?\d+)?)\s*([A-Za-z]*)$")
_UNIT_SCALE = {"": 1.0, "HZ": 1.0, "KHZ": 1e3, "MHZ": 1e6, "GHZ": 1e9, "DBM": 1.0, "DB": 1.0,
               "S": 1.0, "MS": 1e-3, "US": 1e-6}


def parse_number_arg(arg: str) -> float:
    """A decimal number with an optional unit suffix (Hz .. GHz, dB, dBm, s, ms, us)."""
    if not arg:
        raise missing_parameter()
    m = _NUMBER.match(arg.strip())
    if m is None or m.group(2).upper() not in _UNIT_SCALE:
        raise ScpiError(-104, "Data type error")
    return float(m.group(1)) * _UNIT_SCALE[m.group(2).upper()]


def format_nr3(value: float) -> str:
    """X-series style real: '+6.05000000000000E+010'."""
    mant, exp = f"{value:.14E}".split("E")
    sign = "" if mant.startswith("-") else "+"
    return f"{sign}{mant}E{exp[0]}{int(exp[1:]):03d}"


def format_nr1(value: object) -> str:
    return str(int(value))  # type: ignore[call-overload]


def enum_arg(choices: tuple[str, ...]) -> Callable[[str], str]:
    """Accept short or long forms of manual-style tokens ('POSitive'); return the short form."""
    table = {}
    for c in choices:
        short = "".join(ch for ch in c if not ch.islower())
        table[short.upper()] = short
        table[c.upper()] = short

    def parse(arg: str) -> str:
        if not arg:
            raise missing_parameter()
        key = arg.strip().upper().replace(" ", "")
        if key not in table:
            raise illegal_value()
        return table[key]

    return parse


def bool_arg(arg: str) -> bool:
    if not arg.strip():
        raise missing_parameter()
    try:
        return parse_bool(arg)
    except ValueError:
        raise illegal_value() from None


def format_bool(value: object) -> str:
    return "1" if value else "0"


def data_format_arg(arg: str) -> str:
    """ASCii (the ",8" the instrument answers may be sent back), REAL,32 or REAL,64; INTeger,32
    exists on the X-series but is not modeled."""
    key = arg.strip().upper().replace(" ", "")
    if not key:
        raise missing_parameter()
    if key in ("ASC", "ASCII", "ASC,8", "ASCII,8"):
        return "ASC"
    if key in ("REAL,32", "REAL,64"):
        return key
    raise illegal_value()


def format_data_format(value: object) -> str:
    return "ASC,8" if value == "ASC" else str(value)


def mask_arg(arg: str) -> int:
    """An IEEE 488.2 register mask: a number rounded to an integer, 0..255 (else -222)."""
    v = round(parse_number_arg(arg))
    if not 0 <= v <= 255:
        raise ScpiError(-222, "Data out of range")
    return int(v)


def trace_name_arg(arg: str) -> None:
    """The trace parameter of :TRAC:DATA? and :TRAC:CLE: TRACE1..TRACE6."""
    if not re.fullmatch(r"TRACE[1-6]", arg.strip().upper()):
        raise illegal_value() if arg.strip() else missing_parameter()
