"""The wheel holds every package: pyproject lists packages explicitly (auto-discovery would drop
the mapped data packages), so a package added to the source tree must be added there too, or a
plain ``pip install .`` installs a tool that cannot import its own modules."""

from __future__ import annotations

import tomllib
from pathlib import Path

REPO_ROOT = Path(__file__).resolve().parents[2]


def test_every_source_package_is_listed_for_the_wheel():
    config = tomllib.loads((REPO_ROOT / "pyproject.toml").read_text())["tool"]["setuptools"]
    listed = set(config["packages"])
    mapped = set(config["package-dir"])
    source = {".".join(p.parent.relative_to(REPO_ROOT).parts)
              for p in (REPO_ROOT / "raptar_twin").rglob("__init__.py")}
    assert source - listed == set(), f"packages missing from pyproject's list: {sorted(source - listed)}"
    assert listed - source - mapped == set(), f"listed packages that do not exist: {sorted(listed - source - mapped)}"
