"""How the virtual PXA sends a trace: ``:FORMat`` ASCii (comma-separated, 10 significant digits)
or REAL,32 / REAL,64 in an IEEE 488.2 definite-length block ``#<n><len><data>``, in the
``:FORMat:BORDer`` byte order (NORMal big-endian, SWAPped little-endian)."""

from __future__ import annotations

import struct


def ascii_trace(values: list[float]) -> str:
    # One %-format of the whole trace: several times faster than a join of f-strings.
    return ",".join(["%.9E"] * len(values)) % tuple(values)


def real_data(values: list[float], byte_order: str, bits: int = 32) -> bytes:
    order = ">" if byte_order == "NORM" else "<"
    return struct.pack(f"{order}{len(values)}{'f' if bits == 32 else 'd'}", *values)


def real32_data(values: list[float], byte_order: str) -> bytes:
    return real_data(values, byte_order, 32)


def definite_length_block(data: bytes) -> bytes:
    n = str(len(data))
    return b"#" + str(len(n)).encode() + n.encode() + data


def encode_trace(values: list[float], data_format: str, byte_order: str) -> bytes | str:
    if data_format == "ASC":
        return ascii_trace(values)
    return definite_length_block(real_data(values, byte_order, 64 if data_format == "REAL,64" else 32))
