"""The one validator of user-written TOML tables: a typed, path-aware reader over one table.

Every section of a scenario (and the ``[rf]`` table the RF model reads) is read through a
:class:`Table`, so a wrong type, an out-of-range value or an unknown key is always the same
one-line :class:`~raptar_twin.errors.ScenarioError` naming the file, the dotted field path
(``grid.shells[0].radius_m``) and what is wrong. It lives in the base layer because both
``rf`` and ``scenario`` read tables with it.
"""

from __future__ import annotations

import math
import tomllib
from dataclasses import fields
from typing import Any

from raptar_twin.errors import ScenarioError, did_you_mean, unknown_choice

#: The default of a field that has none: reading it from a table that lacks it is an error.
REQUIRED = object()
#: Integers beyond this many bits are no physical quantity (and overflow a float).
MAX_INTEGER_BITS = 64
#: Deepest nesting of tables and arrays an input file may have: the deepest real document
#: (a scenario's ``[[grid.shells]]`` with an array) is four levels, and the TOML parser
#: recurses once per level, so thousands of levels would exhaust Python's stack.
MAX_NESTING = 32


def load_toml(text: str, file: str, what: str = "TOML file") -> dict[str, Any]:
    """``text`` parsed as TOML, or a one-line ScenarioError naming ``file``: a syntax error, or
    nesting deeper than :data:`MAX_NESTING` (so no reader after the parser recurses deeper)."""
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ScenarioError(file, "<toml>", f"not a valid TOML {what}: {exc}") from None
    except RecursionError:  # the parser recurses once per level of inline arrays and tables
        raise ScenarioError(file, "<toml>", f"nested too deep; a {what} has at most "
                            f"{MAX_NESTING} levels") from None
    if _value_depth(data) > MAX_NESTING:
        raise ScenarioError(file, "<toml>", f"nested too deep; a {what} has at most "
                            f"{MAX_NESTING} levels")
    return data


def _value_depth(data: Any) -> int:
    """Nesting depth of parsed TOML (dotted keys nest without brackets), without recursion;
    the walk stops at the first value past MAX_NESTING."""
    deepest, stack = 0, [(data, 1)]
    while stack:
        value, depth = stack.pop()
        deepest = max(deepest, depth)
        if depth > MAX_NESTING:
            break
        children = value.values() if isinstance(value, dict) else value \
            if isinstance(value, list) else ()
        stack.extend((child, depth + 1) for child in children
                     if isinstance(child, (dict, list)))
    return deepest


def type_name(value: Any) -> str:
    """The TOML word for a value's type (``integer``, ``array``, ...), as messages name it."""
    return {bool: "boolean", int: "integer", float: "float", str: "string", list: "array",
            dict: "table"}.get(type(value), type(value).__name__)


class Table:
    """Typed, path-aware reader over one TOML table; rejects keys it was never asked for."""

    def __init__(self, file: str, path: str, data: Any) -> None:
        self.file, self.path = file, path
        if not isinstance(data, dict):
            raise ScenarioError(file, path or "<root>", f"must be a table, got {type_name(data)}")
        self.data = data
        self.seen: set[str] = set()

    def _name(self, key: str) -> str:
        return f"{self.path}.{key}" if self.path else key

    def error(self, key: str, problem: str) -> ScenarioError:
        return ScenarioError(self.file, self._name(key), problem)

    def get(self, key: str, default: Any) -> Any:
        """The raw value of ``key`` (marked as read), or ``default`` when the table lacks it."""
        self.seen.add(key)
        if key not in self.data:
            if default is REQUIRED:
                raise self.error(key, "missing required field" + self._misspelt(key))
            return default
        return self.data[key]

    def _misspelt(self, key: str) -> str:
        """The table's key that looks like a misspelling of the missing ``key`` (one not read
        as a field of its own), named beside it: a typo then says both what is missing and
        what was written instead."""
        import difflib

        unread = [k for k in self.data if k not in self.seen and isinstance(k, str)]
        close = difflib.get_close_matches(key, unread, n=1, cutoff=0.75)
        return (f"; the table has {close[0]!r}, unknown here: a misspelling of {key!r}?"
                if close else "")

    def has(self, key: str) -> bool:
        return key in self.data

    def mark_read(self, keys) -> None:
        """Count ``keys`` as known fields without reading them (another table sets them)."""
        self.seen.update(keys)

    def number(self, key, default=REQUIRED, *, gt=None, ge=None, le=None, lt=None, integer=False):
        value = self.get(key, default)
        if value is default and key not in self.data:
            return value
        return self.check_number(key, value, gt=gt, ge=ge, le=le, lt=lt, integer=integer)

    def check_number(self, key, value, *, gt=None, ge=None, le=None, lt=None, integer=False):
        """``value`` (the field ``key``) as a finite float, or an int with ``integer``, in bounds."""
        kind = "an integer" if integer else "a number"
        ok_types = (int,) if integer else (int, float)
        if isinstance(value, bool) or not isinstance(value, ok_types):
            raise self.error(key, f"must be {kind}, got {type_name(value)} {value!r}")
        self._check_integer_size(key, value)
        if not integer and not math.isfinite(value):
            raise self.error(key, f"must be finite, got {value!r}")
        for bound, test, word in ((gt, lambda v, b: v > b, ">"), (ge, lambda v, b: v >= b, ">="),
                                  (le, lambda v, b: v <= b, "<="), (lt, lambda v, b: v < b, "<")):
            if bound is not None and not test(value, bound):
                raise self.error(key, f"must be {word} {bound}, got {value!r}")
        return int(value) if integer else float(value)

    def _check_integer_size(self, key: str, value: Any) -> None:
        if isinstance(value, int) and value.bit_length() > MAX_INTEGER_BITS:
            raise self.error(key, f"must be a number of sensible size, got an integer of "
                             f"{value.bit_length()} bits")

    def numbers(self, key, default=REQUIRED, *, length=None, **bounds) -> tuple[float, ...]:
        value = self.get(key, default)
        if value is default and key not in self.data:
            return value
        if not isinstance(value, list):
            raise self.error(key, f"must be an array of numbers, got {type_name(value)}")
        if length is not None and len(value) != length:
            raise self.error(key, f"must have {length} elements, got {len(value)}")
        if not value:
            raise self.error(key, "must not be empty")
        return tuple(self.check_number(f"{key}[{i}]", v, **bounds) for i, v in enumerate(value))

    def boolean(self, key, default=REQUIRED) -> bool:
        value = self.get(key, default)
        if not isinstance(value, bool):
            raise self.error(key, f"must be true or false, got {type_name(value)} {value!r}")
        return value

    def string(self, key, default=REQUIRED, *, choices=None) -> str:
        value = self.get(key, default)
        if not isinstance(value, str):
            raise self.error(key, f"must be a string, got {type_name(value)} {value!r}")
        if choices is not None and value not in choices:
            raise self.error(key, unknown_choice("value", value, choices))
        return value

    def plain_fields(self, defaults: Any, what: str) -> dict[str, Any]:
        """Every key of the table as a field of the dataclass instance ``defaults`` whose fields
        are plain bool / str / float: the value checked against the default's type (an integer
        counts as a float), keyed by name. A key that is no field is refused as an unknown
        ``what`` listing the fields, in the table's own key order."""
        valid = {f.name for f in fields(defaults)}
        clean: dict[str, Any] = {}
        for key, value in self.data.items():
            if key not in valid:
                raise self.error(key, unknown_choice(what, key, valid))
            default = getattr(defaults, key)
            if isinstance(default, (bool, str)):
                ok = isinstance(value, type(default))
            else:
                ok = isinstance(value, (int, float)) and not isinstance(value, bool)
            if not ok:
                raise self.error(key, f"must be {type(default).__name__}, got {value!r}")
            if not isinstance(value, bool):
                self._check_integer_size(key, value)
            self.seen.add(key)
            clean[key] = float(value) if isinstance(default, float) else value
        return clean

    def table(self, key) -> Table:
        return Table(self.file, self._name(key), self.get(key, {}))

    def tables(self, key) -> list[Table]:
        value = self.get(key, REQUIRED)
        if not isinstance(value, list) or not value:
            raise self.error(key, "must be a non-empty array of tables ([[...]])")
        return [Table(self.file, f"{self._name(key)}[{i}]", v) for i, v in enumerate(value)]

    def finished(self, spec: Any) -> Any:
        """``spec`` (the section built from this table) once :meth:`finish` found no unknown key."""
        self.finish()
        return spec

    def finish(self) -> None:
        unknown = sorted(set(self.data) - self.seen)
        if unknown:
            valid = ", ".join(sorted(self.seen))
            raise self.error(unknown[0], "unknown field" + did_you_mean(unknown[0], self.seen)
                             + f"; valid fields here: {valid}")
