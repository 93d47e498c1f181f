"""Each module of the robot, physics, sense, topology and control groups states its public
names: `__all__` right after the imports, once, each name bound in the module. Read from the
source (nothing imported), so the check costs no MuJoCo start-up."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

PACKAGE = Path(__file__).resolve().parents[1] / "conro_mj"
GROUPS = ("robot", "physics", "sense", "topology", "control")
MODULES = sorted(p for g in GROUPS for p in (PACKAGE / g).glob("*.py") if p.name != "__init__.py")


def bound_names(tree: ast.Module) -> set[str]:
    """The top-level names a module binds: defs, classes, assignments, imports."""
    names: set[str] = set()
    for node in tree.body:
        if isinstance(node, ast.FunctionDef | ast.ClassDef):
            names.add(node.name)
        elif isinstance(node, ast.Import | ast.ImportFrom):
            names.update((a.asname or a.name).split(".")[0] for a in node.names)
        elif isinstance(node, ast.Assign | ast.AnnAssign):
            targets = node.targets if isinstance(node, ast.Assign) else [node.target]
            for t in targets:
                for n in ast.walk(t):
                    if isinstance(n, ast.Name):
                        names.add(n.id)
    return names


def is_all(node: ast.stmt) -> bool:
    return isinstance(node, ast.Assign) and any(
        isinstance(t, ast.Name) and t.id == "__all__" for t in node.targets)


@pytest.mark.parametrize("path", MODULES, ids=lambda p: f"{p.parent.name}/{p.stem}")
def test_all_follows_the_imports_and_names_what_the_module_binds(path):
    tree = ast.parse(path.read_text(encoding="utf-8"))
    body = tree.body[1:] if ast.get_docstring(tree) is not None else tree.body
    first = next(n for n in body if not isinstance(n, ast.Import | ast.ImportFrom))
    assert is_all(first), f"{path.name}: the first statement after the imports is not __all__"
    assert sum(is_all(n) for n in tree.body) == 1
    names = ast.literal_eval(first.value)
    assert len(names) == len(set(names))
    assert set(names) <= bound_names(tree) - {"__all__"}
