"""The lab station: which robot, which analyzer, where runs go, written down once per lab PC.

A station file is TOML with up to three keys::

    robot = "franka://172.16.0.2"
    analyzer = "TCPIP0::pxa.lab::5025::SOCKET"
    runs_root = "/data/raptar/runs"

It is named by ``--station FILE`` or the ``RAPTAR_STATION`` environment variable (the option
wins). Command-line flags override single settings; without a station everything defaults to
the twin and ``runs/``. :func:`resolve_station` says where each effective value came from.
"""

from __future__ import annotations

import os
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path

from raptar_twin.backends.addresses import FRANKA_SCHEME, TWIN
from raptar_twin.backends.franka_address import parse_franka_url
from raptar_twin.errors import ScenarioError
from raptar_twin.input_files import read_input_bytes
from raptar_twin.toml_table import load_toml

STATION_ENV = "RAPTAR_STATION"
#: Where run directories go when neither a station nor ``--out`` says.
RUNS_ROOT = "runs"
STATION_KEYS = ("robot", "analyzer", "runs_root")
DEFAULTS = {"robot": TWIN, "analyzer": TWIN, "runs_root": RUNS_ROOT}
MAX_STATION_BYTES = 64 << 10


@dataclass(frozen=True)
class Station:
    """Effective settings; ``sources`` maps each key to where its value came from ("default",
    the station file's path, or the command-line flag)."""

    robot: str
    analyzer: str
    runs_root: str
    file: str | None
    sources: Mapping[str, str]

    def to_json_dict(self) -> dict[str, object]:
        return {"station_file": self.file, **{k: getattr(self, k) for k in STATION_KEYS},
                "sources": dict(self.sources)}


def _check(path: str, key: str, value: object) -> str:
    if not isinstance(value, str) or not value.strip():
        raise ScenarioError(path, key, f"must be a non-empty string, got {value!r}")
    robot = key.lstrip("-") == "robot"  # the station file's key or the --robot flag
    if robot and value != TWIN and not value.startswith(FRANKA_SCHEME):
        raise ScenarioError(path, key, f"unknown robot backend {value!r}; valid choices: "
                            f"{TWIN}, {FRANKA_SCHEME}HOST")
    if robot and value != TWIN:
        try:  # the whole address, so a station that names no arm is refused where it is read
            parse_franka_url(value)
        except ScenarioError as exc:
            raise ScenarioError(path, key, exc.problem) from None
    return value


def load_station_file(path: str | os.PathLike[str]) -> dict[str, str]:
    """The settings a station file holds (ScenarioError naming the file and key otherwise)."""
    path = str(path)
    try:
        data = read_input_bytes(path, MAX_STATION_BYTES, what="station file")
    except FileNotFoundError:
        raise ScenarioError(path, "<file>", "no such station file") from None
    except OSError as exc:
        raise ScenarioError(path, "<file>", f"cannot read: {exc.strerror or exc}") from None
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise ScenarioError(path, "<file>", f"not UTF-8 text: {exc.reason}") from None
    table = load_toml(text, path, "station file")
    unknown = sorted(set(table) - set(STATION_KEYS))
    if unknown:
        raise ScenarioError(path, unknown[0], "unknown field; valid fields: "
                            + ", ".join(STATION_KEYS))
    return {key: _check(path, key, value) for key, value in table.items()}


def resolve_station(station_file: str | None = None,
                    overrides: Mapping[str, str | None] | None = None,
                    environ: Mapping[str, str] = os.environ) -> Station:
    """Defaults < the station file (``station_file`` or $RAPTAR_STATION) < ``overrides``
    (command-line flags; None entries are not given)."""
    file = station_file or environ.get(STATION_ENV) or None
    values, sources = dict(DEFAULTS), {k: "default" for k in STATION_KEYS}
    if file:
        for key, value in load_station_file(file).items():
            values[key], sources[key] = value, str(Path(file))
    for key, value in (overrides or {}).items():
        if value is not None:
            values[key], sources[key] = _check("<command line>", f"--{key}", value), \
                f"--{key.replace('_', '-')}"
    return Station(values["robot"], values["analyzer"], values["runs_root"], file, sources)
