"""Import rules of DESIGN.md, checked on the source (not by convention)."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

PKG = Path(__file__).resolve().parents[2] / "src" / "raptar_twin"


def _imports(path: Path) -> set[str]:
    tree = ast.parse(path.read_text())
    out = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            out.update(a.name for a in node.names)
        elif isinstance(node, ast.ImportFrom) and node.module:
            out.add(node.module)
    return out


def test_controller_imports_only_the_backend_protocols():
    imports = _imports(PKG / "controller.py")
    backend = {m for m in imports if m.startswith("raptar_twin.backends")}
    assert backend == {"raptar_twin.backends.protocols"}
    assert not any(m.split(".")[0] in {"mujoco", "pyvisa", "franky", "ompl", "rerun"}
                   for m in imports)


@pytest.mark.parametrize("lib,owner", [("pyvisa", "backends/pxa.py"), ("franky", "backends/franka.py"),
                                       ("ompl", "planning.py"), ("rerun", "viz.py")])
def test_each_external_stack_lives_in_one_module(lib, owner):
    users = {p.relative_to(PKG).as_posix() for p in PKG.rglob("*.py")
             if any(m == lib or m.startswith(lib + ".") for m in _imports(p))}
    assert users <= {owner}, users


@pytest.mark.parametrize("module", ["metrics.py", "report.py", "journal.py"])
def test_metrics_and_report_never_import_mujoco(module):
    assert not any(m.startswith("mujoco") for m in _imports(PKG / module))
