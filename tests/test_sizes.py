"""Sizes the code keeps to: no module of ``lib/`` over 800 lines, no function over 80 (DESIGN.md, "Conventions").

Every module and every function (methods and nested functions too) is measured from the source with ``ast``.
A function inlined on purpose for speed may be longer when its docstring says "hot path" and why.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
LIB = ROOT / "lib"
MAX_MODULE_LINES = 800
MAX_FUNCTION_LINES = 80


def module_sizes() -> dict[str, int]:
    """Lines of every module of ``lib/``, by its path below ``lib/``."""
    return {str(p.relative_to(LIB)): len(p.read_text().splitlines()) for p in sorted(LIB.rglob("*.py"))}


def long_functions(source: str, limit: int = MAX_FUNCTION_LINES) -> list[tuple[str, int]]:
    """(qualified name, lines) of every function of ``source`` longer than ``limit`` whose docstring does not
    call it a hot path."""
    found = []

    def walk(node: ast.AST, prefix: str) -> None:
        for child in ast.iter_child_nodes(node):
            if isinstance(child, (ast.FunctionDef, ast.AsyncFunctionDef)):
                lines = child.end_lineno - child.lineno + 1  # type: ignore[operator]
                if lines > limit and "hot path" not in (ast.get_docstring(child) or "").lower():
                    found.append((prefix + child.name, lines))
                walk(child, f"{prefix}{child.name}.")
            elif isinstance(child, ast.ClassDef):
                walk(child, f"{prefix}{child.name}.")

    walk(ast.parse(source), "")
    return found


def test_no_module_is_over_the_limit() -> None:
    sizes = module_sizes()
    assert sizes
    over = {m: n for m, n in sizes.items() if n > MAX_MODULE_LINES}
    assert not over, f"modules over {MAX_MODULE_LINES} lines (split them by role): {over}"


def test_no_function_is_over_the_limit() -> None:
    over = [f"{p.relative_to(LIB)}: {name} ({n} lines)" for p in sorted(LIB.rglob("*.py"))
            for name, n in long_functions(p.read_text())]
    assert not over, (f"functions over {MAX_FUNCTION_LINES} lines (split them, or say 'hot path' and why in the "
                      "docstring of one inlined on purpose):\n" + "\n".join(over))


@pytest.mark.parametrize("doc, flagged", [("Add two numbers.", True), ("A hot path: inlined for speed.", False)])
def test_the_checker_measures_methods_and_honours_hot_paths(doc: str, flagged: bool) -> None:
    body = "\n".join(f"        x{i} = {i}" for i in range(MAX_FUNCTION_LINES))
    source = f'class A:\n    def f(self):\n        """{doc}"""\n{body}\n\n\ndef g():\n    return 1\n'
    assert long_functions(source) == ([("A.f", MAX_FUNCTION_LINES + 2)] if flagged else [])
