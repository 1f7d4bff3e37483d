"""The rooms of the tree and the direction of their imports (issue 16; README "Layout").

Every import of a project module (module level or inside a function) is read from the source with ``ast``.
A room may import its own modules and the rooms below it, never one above: the library never imports the
paper artifact or the benchmarks, the algorithms know nothing of tasks, experiments or files. Imports inside
functions hide edges, so the project's own modules import each other at module level, with the exceptions
listed (each with its reason).
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
SOURCES = [*sorted((ROOT / "lib").rglob("*.py")), *sorted((ROOT / "benchmarks").rglob("*.py"))]
PROJECT = ("curiosity_replay", "curiosity_paper", "benchmarks")

#: Rooms, lowest first. A module may import rooms of a lower or equal rank (equal: its own room).
RANKS = {
    "curiosity_replay.paths": 0,
    "curiosity_replay.statecheck": 0,
    "curiosity_replay.validation": 0,
    "curiosity_replay.extras": 0,
    "curiosity_replay.algos": 1,
    "curiosity_replay.tasks": 2,
    "curiosity_replay.analysis": 2,
    "curiosity_replay.experiments": 3,
    "curiosity_replay.integrations": 4,
    "curiosity_replay": 5,  # the package's __init__ / __main__: the public API, re-exported from every room
    "curiosity_paper": 6,
    "benchmarks": 6,
}
#: Edges that go up a room, each with its reason.
UPWARD = {
    # A Gymnasium id accepts profile= (issue 14): a profile's schedule is the configuration's to resolve,
    # and config imports tasks.schedules at module level, so this one edge waits for the call.
    ("curiosity_replay.tasks.scheduled", "curiosity_replay.experiments.config"),
}
#: Imports of project modules inside functions, each with its reason.
DEFERRED = {
    ("curiosity_replay.tasks.scheduled", "curiosity_replay.experiments.config"),  # see UPWARD
}


def module_name(path: Path) -> str:
    rel = path.relative_to(ROOT / "lib" if path.is_relative_to(ROOT / "lib") else ROOT).with_suffix("")
    parts = rel.parts[:-1] if rel.name == "__init__" else rel.parts
    return ".".join(parts)


def room(module: str) -> str:
    """The longest key of :data:`RANKS` that is ``module`` or a parent package of it."""
    best = max((r for r in RANKS if module == r or module.startswith(r + ".")), key=len, default=None)
    if best is None:
        raise AssertionError(f"{module} is in no room of RANKS; add its room to tests/test_layers.py")
    return best


def project_imports(path: Path) -> list[tuple[str, bool, int]]:
    """(imported module, inside a function, line) for every import of a project module in ``path``."""
    tree = ast.parse(path.read_text(), filename=str(path))
    nested: set[int] = set()
    for node in ast.walk(tree):
        if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
            nested.update(id(sub) for sub in ast.walk(node) if sub is not node)
    found = []
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            # `from curiosity_replay import paths` imports the module curiosity_replay.paths.
            mods = [f"{node.module}.{a.name}" if is_module(f"{node.module}.{a.name}") else node.module
                    for a in node.names]
        elif isinstance(node, ast.Import):
            mods = [a.name for a in node.names]
        else:
            continue
        found += [(m, id(node) in nested, node.lineno) for m in dict.fromkeys(mods) if m.split(".")[0] in PROJECT]
    return found


def is_module(name: str) -> bool:
    """Whether ``name`` is a module or package of the tree (lib/ or the repository root)."""
    rel = Path(*name.split("."))
    return any((base / rel).with_suffix(".py").is_file() or (base / rel / "__init__.py").is_file()
               for base in (ROOT / "lib", ROOT))


def edges() -> list[tuple[str, str, bool, str]]:
    out = []
    for path in SOURCES:
        me = module_name(path)
        for target, deferred, line in project_imports(path):
            out.append((me, target, deferred, f"{path.relative_to(ROOT)}:{line}"))
    return out


def test_every_source_file_is_in_a_room() -> None:
    assert SOURCES
    for path in SOURCES:
        room(module_name(path))


def test_no_room_imports_a_room_above_it() -> None:
    bad = [f"{where}: {me} ({room(me)}) imports {target} ({room(target)})"
           for me, target, _, where in edges()
           if RANKS[room(target)] > RANKS[room(me)] and (me, target) not in UPWARD]
    assert not bad, "imports that go up a room:\n" + "\n".join(bad)


def test_the_library_never_imports_the_artifact_or_the_benchmarks() -> None:
    bad = [f"{where}: {me} imports {target}" for me, target, _, where in edges()
           if me.startswith("curiosity_replay") and target.split(".")[0] in ("curiosity_paper", "benchmarks")]
    assert not bad, "\n".join(bad)


def test_project_modules_import_each_other_at_module_level() -> None:
    bad = [f"{where}: {me} imports {target} inside a function" for me, target, deferred, where in edges()
           if deferred and (me, target) not in DEFERRED]
    assert not bad, "imports hidden in functions (hoist them, or list them with a reason):\n" + "\n".join(bad)


@pytest.mark.parametrize("exceptions", [UPWARD, DEFERRED])
def test_every_listed_exception_still_exists(exceptions: set[tuple[str, str]]) -> None:
    present = {(me, target) for me, target, _, _ in edges()}
    assert exceptions <= present, f"stale exceptions (remove them): {sorted(exceptions - present)}"


def test_the_checker_sees_upward_and_deferred_imports(tmp_path: Path) -> None:
    """The AST reader itself: a function-level import and a `from package import module` are both found."""
    src = tmp_path / "x.py"
    src.write_text("from curiosity_replay import paths\n\ndef f():\n    from curiosity_paper import report\n")
    assert project_imports(src) == [("curiosity_replay.paths", False, 1), ("curiosity_paper.report", True, 4)]


def test_names_loaded_on_first_use_are_visible_edges() -> None:
    """The package's lazy names (``curiosity_replay.ON_FIRST_USE``) are edges too: each names a module of the
    tree in a room the package may import, and resolves to that module's object."""
    import importlib

    import curiosity_replay

    for name, module in curiosity_replay.ON_FIRST_USE.items():
        assert is_module(module), module
        assert RANKS[room(module)] <= RANKS["curiosity_replay"], module
        assert name in curiosity_replay.__all__
        assert getattr(curiosity_replay, name) is getattr(importlib.import_module(module), name)
    with pytest.raises(AttributeError, match="no attribute 'not_a_name'"):
        curiosity_replay.not_a_name  # noqa: B018


def test_importing_the_package_loads_no_table_or_plotting_library() -> None:
    """``import curiosity_replay`` (and the buffers) stays light: the heavy libraries load when used."""
    import subprocess
    import sys

    code = ("import sys, curiosity_replay; from curiosity_replay.algos.buffers import make_buffer; "
            "print(sorted(m for m in ('pandas', 'pyarrow', 'mujoco', 'matplotlib', 'seaborn') if m in sys.modules))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True, cwd="/")
    assert out.stdout.strip() == "[]"
