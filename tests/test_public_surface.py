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


STAGES = ("robot", "physics", "sense", "topology", "control", "runs")  # the order data flows
BASE = ("errors", "paths", "progress")  # shared by every stage, importing none of them


def imported_groups(tree: ast.Module) -> set[str]:
    """The conro_mj groups or top-level modules a module imports, at any depth (an import
    inside a function counts too)."""
    out = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom) and node.module:
            names = [node.module] + [f"{node.module}.{a.name}" for a in node.names]
        elif isinstance(node, ast.Import):
            names = [a.name for a in node.names]
        else:
            continue
        for name in names:
            parts = name.split(".")
            if parts[0] == "conro_mj" and len(parts) > 1:
                out.add(parts[1])
    return out


LAYERED = sorted(p for g in (*STAGES, None) for p in
                 ((PACKAGE / g).glob("*.py") if g else [PACKAGE / f"{b}.py" for b in BASE]))


@pytest.mark.parametrize("path", LAYERED, ids=lambda p: f"{p.parent.name}/{p.stem}")
def test_no_stage_imports_a_later_one(path):
    """Data flows one way, robot -> physics -> sense -> topology -> control -> runs: a module
    imports its own stage, earlier ones and the shared base, never a later stage (nor the
    command line); the base modules import no stage."""
    stage = path.parent.name if path.parent != PACKAGE else None
    allowed = set(BASE) | (set(STAGES[:STAGES.index(stage) + 1]) if stage else set())
    tree = ast.parse(path.read_text())
    found = {g for g in imported_groups(tree) if g in STAGES or g == "cli"}
    assert found <= allowed, f"{path.relative_to(PACKAGE)} imports {sorted(found - allowed)}"
