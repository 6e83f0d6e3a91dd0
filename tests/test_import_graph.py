"""The package's modules import each other without cycles, and the packages one way
(traffic ← control ← sim, vision apart from sim; see docs/architecture.md)."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

SRC = Path(__file__).resolve().parents[1] / "src" / "signalsight"
ALLOWED = {"traffic": {"traffic"}, "control": {"traffic", "control"}}
PACKAGES = {"traffic", "control", "vision", "sim", "experiments", "serve", "cli"}


def _module(path: Path) -> str:
    rel = path.relative_to(SRC.parent).with_suffix("")
    parts = list(rel.parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def _imports(path: Path) -> set[str]:
    """Every signalsight module ``path`` imports, at the top or inside a function (not the ones
    only type checkers see)."""
    tree = ast.parse(path.read_text(encoding="utf-8"))
    guarded: set[int] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.If) and "TYPE_CHECKING" in ast.dump(node.test):
            guarded.update(id(n) for n in ast.walk(node))
    out: set[str] = set()
    for node in ast.walk(tree):
        if id(node) in guarded:
            continue
        if isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            if node.module.startswith("signalsight"):
                out.add(node.module)
                out.update(f"{node.module}.{a.name}" for a in node.names)
        elif isinstance(node, ast.Import):
            out.update(a.name for a in node.names if a.name.startswith("signalsight"))
    return out


def _graph() -> dict[str, set[str]]:
    modules = {_module(p): p for p in SRC.rglob("*.py")}
    return {m: {i for i in _imports(p) if i in modules and i != m} for m, p in modules.items()}


def _top_level_graph() -> dict[str, set[str]]:
    """Imports at module level only: what runs when a module is imported (a cycle here fails)."""
    modules = {_module(p): p for p in SRC.rglob("*.py")}
    graph: dict[str, set[str]] = {}
    for m, p in modules.items():
        tree = ast.parse(p.read_text(encoding="utf-8"))
        deps: set[str] = set()
        for node in tree.body:
            if isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
                deps.add(node.module)
                deps.update(f"{node.module}.{a.name}" for a in node.names)
        graph[m] = {d for d in deps if d in modules and d != m}
    return graph


def _cycle(graph: dict[str, set[str]]) -> list[str] | None:
    state: dict[str, int] = {}
    stack: list[str] = []

    def visit(m: str) -> list[str] | None:
        state[m] = 1
        stack.append(m)
        for d in sorted(graph[m]):
            if state.get(d) == 1:
                return [*stack[stack.index(d) :], d]
            if d not in state:
                found = visit(d)
                if found:
                    return found
        stack.pop()
        state[m] = 2
        return None

    for m in sorted(graph):
        if m not in state:
            found = visit(m)
            if found:
                return found
    return None


def test_no_module_level_import_cycle():
    graph = _top_level_graph()
    # a package's __init__ re-exporting its modules is not a cycle through them
    graph = {m: {d for d in deps if not m.startswith(d + ".")} for m, deps in graph.items()}
    assert _cycle(graph) is None, " -> ".join(_cycle(graph) or [])


@pytest.mark.parametrize("package", ["traffic", "control"])
def test_the_lower_packages_import_no_higher_one(package):
    for path in (SRC / package).rglob("*.py"):
        for imported in _imports(path):
            top = imported.split(".")[1] if imported.count(".") else ""
            if top in PACKAGES:
                assert top in ALLOWED[package], f"{_module(path)} imports {imported}"


def test_the_cycle_finder_finds_a_cycle():
    assert _cycle({"a": {"b"}, "b": {"c"}, "c": {"a"}}) == ["a", "b", "c", "a"]
    assert _cycle({"a": {"b"}, "b": set()}) is None


def test_guard_and_sequencer_share_the_state_module_not_each_other():
    graph = _graph()
    assert "signalsight.control.signal" not in graph["signalsight.control.guard"]
    assert "signalsight.control.state" in graph["signalsight.control.guard"]
    assert "signalsight.control.guard" in graph["signalsight.control.signal"]
