"""Typed fields of a journal line: JSON values (numpy scalars included) checked into the
builtins a record holds, each refusal a :class:`RecordFieldError` naming the field."""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

from raptar_twin.errors import RecordFieldError


def native(value: Any) -> Any:
    """numpy scalars -> Python scalars (json and canonical repr need the builtins)."""
    item = getattr(value, "item", None)
    if item is not None and not isinstance(value, (list, tuple, str, bytes)):
        try:
            return item()
        except (TypeError, ValueError):
            return value
    return value


def as_float(name: str, value: Any, *, allow_none: bool = False) -> float | None:
    value = native(value)
    if value is None:
        if allow_none:
            return None
        raise RecordFieldError(name, "required, got None")
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise RecordFieldError(name, f"expected a number, got {value!r}")
    try:
        out = float(value)
    except OverflowError:  # an integer too large for a float (a hand-edited journal)
        raise RecordFieldError(name, f"must be finite, got an integer of {value.bit_length()} bits") from None
    if not math.isfinite(out):
        raise RecordFieldError(name, f"must be finite, got {out!r}")
    return out


def as_bool(name: str, value: Any) -> bool:
    value = native(value)
    if not isinstance(value, bool):
        raise RecordFieldError(name, f"expected true/false, got {value!r}")
    return value


def as_vector(name: str, value: Any, length: int) -> tuple[float, ...] | None:
    if value is None:
        return None
    try:
        items = list(value)
    except TypeError:
        raise RecordFieldError(name, f"expected a list of {length} numbers, got {value!r}") from None
    if len(items) != length:
        raise RecordFieldError(name, f"expected {length} numbers, got {len(items)}")
    return tuple(as_float(f"{name}[{i}]", v) for i, v in enumerate(items))  # type: ignore[misc]


def as_series(name: str, value: Any, max_length: int) -> tuple[float, ...] | None:
    """A list of 0..``max_length`` finite numbers (None stays None)."""
    if value is None:
        return None
    if isinstance(value, (str, bytes, Mapping)):
        raise RecordFieldError(name, f"expected a list of numbers, got {value!r}")
    try:
        items = list(value)
    except TypeError:
        raise RecordFieldError(name, f"expected a list of numbers, got {value!r}") from None
    if len(items) > max_length:
        raise RecordFieldError(name, f"at most {max_length} numbers, got {len(items)}")
    return tuple(as_float(f"{name}[{i}]", v) for i, v in enumerate(items))  # type: ignore[misc]
