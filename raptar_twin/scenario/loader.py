"""Finding and reading a scenario file: a path, or a shipped scenario by name; the bytes read
with a size cap and decoded, then parsed by :func:`~raptar_twin.scenario.spec.parse_scenario`."""

from __future__ import annotations

from importlib import resources
from pathlib import Path

from raptar_twin.errors import ScenarioError, did_you_mean
from raptar_twin.input_files import read_input_bytes
from raptar_twin.scenario.spec import Scenario, parse_scenario


#: A scenario file is a few kB; anything larger (or endless, like /dev/zero) is refused unread.
MAX_SCENARIO_BYTES = 1_000_000


def shipped_scenario_names() -> tuple[str, ...]:
    """Names of the scenarios installed with the package (``raptar_twin.scenarios``)."""
    return tuple(sorted(p.name[:-5] for p in resources.files("raptar_twin.scenarios").iterdir()
                        if p.name.endswith(".toml")))


def resolve_scenario_path(name_or_path: str | Path) -> Path:
    """A path as given when it exists; else a shipped scenario by name (``table4_8cm_20deg``, with
    or without ``.toml``). Neither: ScenarioError listing the shipped names."""
    p = Path(name_or_path)
    if p.exists() or p.parent != Path("."):
        return p
    name = p.name[:-5] if p.name.endswith(".toml") else p.name
    shipped = resources.files("raptar_twin.scenarios") / f"{name}.toml"
    if shipped.is_file():
        return Path(str(shipped))
    names = shipped_scenario_names()
    raise ScenarioError(str(p), "<file>", "no such scenario file or shipped scenario name"
                        + did_you_mean(name, names) + "; shipped scenarios: " + ", ".join(names))


def load_scenario(name_or_path: str | Path) -> Scenario:
    """Read and validate a scenario file, or a shipped scenario by name."""
    p = resolve_scenario_path(name_or_path)
    try:
        data = read_input_bytes(p, MAX_SCENARIO_BYTES, what="scenario file")
    except FileNotFoundError:
        raise ScenarioError(str(p), "<file>", "no such scenario file") from None
    except OSError as exc:
        raise ScenarioError(str(p), "<file>", f"cannot read: {exc.strerror or exc}") from None
    if len(data) > MAX_SCENARIO_BYTES:
        raise ScenarioError(str(p), "<file>", f"larger than {MAX_SCENARIO_BYTES} bytes; not a "
                            "scenario file")
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise ScenarioError(str(p), "<file>", f"not a scenario file (not UTF-8 text: "
                            f"{exc.reason} at byte {exc.start})") from None
    return parse_scenario(text, str(p))
