"""The package stays readable in small pieces: no module over 600 lines, no function over 60
lines, no function with more than 8 parameters (``self`` and ``cls`` not counted).

Measured over the AST of every module of the package, so a new long function or a wide signature
fails here with its file, line and size, not in a review.
"""

from __future__ import annotations

import ast
from pathlib import Path

PACKAGE = Path(__file__).resolve().parents[2] / "raptar_twin"
MAX_MODULE_LINES = 600
MAX_FUNCTION_LINES = 60
MAX_PARAMETERS = 8


def _modules() -> list[Path]:
    return sorted(PACKAGE.rglob("*.py"))


def _functions(path: Path):
    tree = ast.parse(path.read_text(encoding="utf-8"), filename=str(path))
    for node in ast.walk(tree):
        if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
            yield node


def function_lines(node: ast.FunctionDef | ast.AsyncFunctionDef) -> int:
    """Lines from ``def`` to the function's last line (signature, docstring and body; decorators
    not counted)."""
    return node.end_lineno - node.lineno + 1


def parameter_count(node: ast.FunctionDef | ast.AsyncFunctionDef) -> int:
    args = node.args
    names = [a.arg for a in (*args.posonlyargs, *args.args, *args.kwonlyargs)]
    if args.vararg is not None:
        names.append(args.vararg.arg)
    if args.kwarg is not None:
        names.append(args.kwarg.arg)
    return len([n for n in names if n not in ("self", "cls")])


def _where(path: Path, node: ast.AST) -> str:
    return f"{path.relative_to(PACKAGE.parent)}:{node.lineno} {getattr(node, 'name', '')}"


def test_the_package_is_found() -> None:
    assert len(_modules()) > 50  # a wrong PACKAGE path would make every test below pass


def test_no_module_is_longer_than_600_lines() -> None:
    long = {str(p.relative_to(PACKAGE.parent)): n for p in _modules()
            if (n := len(p.read_text(encoding="utf-8").splitlines())) > MAX_MODULE_LINES}
    assert not long, f"modules over {MAX_MODULE_LINES} lines: {long}"


def test_no_function_is_longer_than_60_lines() -> None:
    long = [f"{_where(p, f)}: {function_lines(f)} lines" for p in _modules()
            for f in _functions(p) if function_lines(f) > MAX_FUNCTION_LINES]
    assert not long, "functions over 60 lines:\n" + "\n".join(long)


def test_no_function_takes_more_than_8_parameters() -> None:
    wide = [f"{_where(p, f)}: {parameter_count(f)} parameters" for p in _modules()
            for f in _functions(p) if parameter_count(f) > MAX_PARAMETERS]
    assert not wide, "functions with more than 8 parameters:\n" + "\n".join(wide)


def test_the_measures_count_what_they_say() -> None:
    source = ("def f(self, a, b=1, *rest, c, **kw):\n"
              "    '''doc'''\n"
              "    x = 1\n"
              "    return x\n")
    node = ast.parse(source).body[0]
    assert parameter_count(node) == 5
    assert function_lines(node) == 4
