"""The layering of docs/architecture.md, checked on the source (``ast``), not by convention.

Every import counts, including those inside functions and under ``TYPE_CHECKING``: a lazy import
is still a dependency.
"""

from __future__ import annotations

import ast
import re
from collections import defaultdict
from pathlib import Path

import pytest

PKG = Path(__file__).resolve().parents[2] / "raptar_twin"
ARCHITECTURE = PKG.parent / "docs" / "architecture.md"

# Bottom to top; a module may import its own layer and the layers below it, never above.
LAYERS: tuple[tuple[str, tuple[str, ...]], ...] = (
    ("base", ("errors", "geometry", "files", "input_files", "records", "record_fields", "arm",
              "analyzer_limits", "run_layout", "exit_codes", "toml_table")),
    ("rf", ("rf",)),
    ("scenario", ("scenario",)),
    ("cell", ("cell",)),
    ("motion", ("motion",)),
    ("backends", ("backends",)),
    ("analysis", ("analysis",)),
    ("campaign", ("campaign",)),
    ("studies", ("studies",)),
    ("api", ("__init__",)),
    ("cli", ("cli", "__main__")),
)
# Each external stack is imported by exactly one module.
OWNERS = {
    "ompl": "motion/joint_planner.py",
    "pyvisa": "backends/pxa/driver.py",
    "franky": "backends/franka.py",
    "rerun": "campaign/viz.py",
    "dask": "studies/dask_runner.py",
    "xarray": "analysis/dataset.py",
}
NO_MUJOCO = ("analysis", "records.py", "files.py", "campaign/journal.py", "scenario", "rf")


def _module_name(path: Path) -> str:
    rel = path.relative_to(PKG).with_suffix("")
    parts = rel.parts[:-1] if rel.name == "__init__" and len(rel.parts) > 1 else rel.parts
    return ".".join(("raptar_twin", *parts))


def _imports(path: Path) -> set[str]:
    out = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            out.update(a.name for a in node.names)
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            out.add(node.module)
            out.update(f"{node.module}.{a.name}" for a in node.names)
    return out


MODULES = {p: _module_name(p) for p in sorted(PKG.rglob("*.py"))}
KNOWN = set(MODULES.values())


def _internal_imports(path: Path) -> set[str]:
    """raptar_twin modules ``path`` imports (``from pkg import mod`` resolves to ``pkg.mod``)."""
    return {m for m in _imports(path) if m in KNOWN} - {MODULES[path]}


def _layer(module: str) -> int:
    parts = module.split(".")
    top = parts[1] if len(parts) > 1 else "__init__"
    for index, (_, members) in enumerate(LAYERS):
        if top in members:
            return index
    raise AssertionError(f"{module} is in no layer of LAYERS; add it to docs/architecture.md")


def test_every_module_has_a_layer():
    for module in KNOWN:
        _layer(module)


def upward_imports(modules: dict[str, set[str]]) -> list[str]:
    """Every import in ``modules`` (module -> the raptar_twin modules it imports) of a layer
    above the importer's, as one line each."""
    violations = []
    for module, targets in sorted(modules.items()):
        for target in sorted(targets):
            if _layer(target) > _layer(module):
                violations.append(f"{module} ({LAYERS[_layer(module)][0]}) imports {target} "
                                  f"({LAYERS[_layer(target)][0]})")
    return violations


def test_imports_point_down_only():
    violations = upward_imports({module: _internal_imports(path)
                                 for path, module in MODULES.items()})
    assert not violations, "\n".join(violations)


def test_an_upward_import_is_caught(tmp_path):
    """The check itself: a module of rf importing the campaign, written as source and read
    through the same AST walk, is reported; its downward imports are not."""
    source = tmp_path / "upward.py"
    source.write_text("from raptar_twin.errors import ScenarioError\n"
                      "def f():\n"
                      "    from raptar_twin.campaign.run import run_campaign\n")
    targets = {m for m in _imports(source) if m in KNOWN}
    assert targets == {"raptar_twin.errors", "raptar_twin.campaign.run"}
    found = upward_imports({"raptar_twin.rf.upward": targets})
    assert found == ["raptar_twin.rf.upward (rf) imports raptar_twin.campaign.run (campaign)"]


def test_no_import_cycles():
    graph = {MODULES[p]: _internal_imports(p) for p in MODULES}
    # A package's __init__ importing its own submodules is not a cycle of responsibility.
    for module, targets in graph.items():
        graph[module] = {t for t in targets if not t.startswith(module + ".")}
    state: dict[str, int] = defaultdict(int)
    stack: list[str] = []

    def visit(node: str) -> None:
        state[node] = 1
        stack.append(node)
        for nxt in sorted(graph.get(node, ())):
            if state[nxt] == 1:
                raise AssertionError("import cycle: " + " -> ".join(stack[stack.index(nxt):] + [nxt]))
            if state[nxt] == 0:
                visit(nxt)
        stack.pop()
        state[node] = 2

    for node in sorted(graph):
        if state[node] == 0:
            visit(node)


def _is_cli(module: str) -> bool:
    return module == "raptar_twin.cli" or module.startswith("raptar_twin.cli.")


def test_nothing_imports_the_cli():
    importers = {MODULES[p] for p in MODULES
                 if any(_is_cli(m) for m in _internal_imports(p)) and not _is_cli(MODULES[p])}
    assert importers <= {"raptar_twin.__main__"}, importers


def test_controller_imports_only_the_backend_protocols():
    imports = _imports(PKG / "campaign" / "controller.py")
    backend = {m for m in imports if m.startswith("raptar_twin.backends")}
    assert backend <= {"raptar_twin.backends.protocols"} | {
        f"raptar_twin.backends.protocols.{n}" for n in
        ("AnalyzerSettings", "Clock", "ConvergedDwell", "RobotBackend", "ScanObserver",
         "SpectrumAnalyzer")}, backend
    assert not any(m.split(".")[0] in {"mujoco", "pyvisa", "franky", "ompl", "rerun", "dask"}
                   for m in imports)


@pytest.mark.parametrize("lib", sorted(OWNERS))
def test_each_external_stack_is_imported_by_exactly_one_module(lib):
    users = {p.relative_to(PKG).as_posix() for p in MODULES
             if any(m == lib or m.startswith(lib + ".") for m in _imports(p))}
    assert users == {OWNERS[lib]}, users


@pytest.mark.parametrize("where", NO_MUJOCO)
def test_results_scenarios_and_rf_never_import_mujoco(where):
    paths = [p for p in MODULES if p.relative_to(PKG).as_posix().startswith(where)]
    assert paths
    for path in paths:
        assert not any(m.split(".")[0] == "mujoco" for m in _imports(path)), path


def architecture_layers(text: str) -> list[tuple[str, list[str]]]:
    """The layer table of docs/architecture.md: (layer, backticked members) per row, in order.

    A member written ``name/`` is a package, ``name`` a top-level module."""
    lines = text.splitlines()
    header = lines.index("| layer | members | owns |")
    rows = []
    for line in lines[header + 2:]:
        if not line.startswith("| "):
            break
        layer, members = (cell.strip() for cell in line.strip("|").split("|")[:2])
        rows.append((layer, re.findall(r"`([^`]+)`", members)))
    return rows


def test_architecture_doc_lists_exactly_the_layers_of_the_test():
    rows = architecture_layers(ARCHITECTURE.read_text())
    assert [layer for layer, _ in rows] == [name for name, _ in LAYERS]
    for (layer, written), (_, members) in zip(rows, dict(LAYERS).items()):
        assert sorted(m.rstrip("/") for m in written) == sorted(members), layer
        for member in written:
            if member.endswith("/"):
                assert (PKG / member).is_dir(), f"{layer}: {member} is not a package"
            else:
                assert (PKG / f"{member}.py").is_file(), f"{layer}: {member} is not a module"


def test_every_top_level_module_and_package_is_in_a_layer():
    tops = {p.stem for p in PKG.glob("*.py")} | {p.name for p in PKG.iterdir()
                                                 if (p / "__init__.py").is_file()}
    listed = {m for _, members in LAYERS for m in members}
    assert tops == listed, (tops - listed, listed - tops)


def test_every_subpackage_says_what_it_owns():
    for init in PKG.rglob("__init__.py"):
        doc = ast.get_docstring(ast.parse(init.read_text()))
        assert doc and len(doc.split()) >= 12, f"{init.relative_to(PKG)} needs a docstring"
