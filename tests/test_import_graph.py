"""The package's modules import each other without cycles, and the packages one way
(traffic ← control ← sim, vision apart from sim; see docs/architecture.md)."""

from __future__ import annotations

import ast
import importlib.util
from pathlib import Path

import pytest

SRC = Path(__file__).resolve().parents[1] / "src" / "signalsight"
SCRIPT = SRC.parents[1] / "scripts" / "architecture_diagram.py"
ALLOWED = {"traffic": {"traffic"}, "control": {"traffic", "control"}}
PACKAGES = {"traffic", "control", "vision", "sim", "experiments", "serve", "cli"}


def _load_walker():
    """The import walker of scripts/architecture_diagram.py: the diagram and these rules read the
    imports one way."""
    spec = importlib.util.spec_from_file_location("architecture_diagram", SCRIPT)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


_walker = _load_walker()
_module = _walker.module_name
_imports = _walker.imports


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


# -- the rooms (issue 29): subpackages by job, arrows one way --------------------------------
def _room(module: str) -> str:
    """``vision.count``, ``experiments.paper``, ``serve``; a package's loose modules are its own
    room (``vision``: pipeline, sensor), a top-level module is ``signalsight``."""
    parts = module.split(".")[1:]
    if not parts or not (SRC / parts[0]).is_dir():
        return "signalsight"
    if (
        parts[0] in ("vision", "experiments")
        and len(parts) > 1
        and (SRC / parts[0] / parts[1]).is_dir()
    ):
        return f"{parts[0]}.{parts[1]}"
    return parts[0]


def _room_imports() -> dict[str, dict[str, list[str]]]:
    """Per room, the rooms its modules import, with the modules that do."""
    out: dict[str, dict[str, list[str]]] = {}
    for path in SRC.rglob("*.py"):
        if path.name == "__main__.py":  # ``python -m``: the command line's own entry
            continue
        here = _room(_module(path))
        for imported in _imports(path):
            there = _room(imported)
            if there != here:
                out.setdefault(here, {}).setdefault(there, []).append(_module(path))
    return out


# what each room of vision/ may import besides traffic (the folders are the pipeline's order)
VISION_ROOMS = {
    "vision.camera": set(),
    "vision.detect": set(),
    "vision.track": set(),
    "vision.count": {"vision.camera"},
    "vision.approach": {"vision.camera"},
    "vision.render": {"vision.camera"},
    "vision.calibration": {"vision.camera", "vision.count", "vision.approach"},
    "vision": {"vision.count", "vision.detect", "vision.track", "vision.approach"},
    "vision.io": {"vision", "vision.count", "vision.detect", "vision.track"},
}
# experiments/: shared text and detectors < the paper < evaluations < single commands < compare
EXPERIMENT_ROOMS = {
    "experiments": set(),
    "experiments.paper": {"experiments"},
    "experiments.train": set(),
    "experiments.evaluate": {"experiments", "experiments.paper"},
    "experiments.commands": {"experiments", "experiments.paper"},
    "experiments.compare": {
        "experiments",
        "experiments.paper",
        "experiments.evaluate",
        "experiments.commands",
    },
}
OUTSIDE = {"traffic", "control", "sim", "signalsight"}


@pytest.mark.parametrize("room", sorted(VISION_ROOMS))
def test_each_vision_room_imports_only_the_rooms_before_it(room):
    allowed = VISION_ROOMS[room] | {"traffic", "signalsight"}
    got = _room_imports().get(room, {})
    bad = {r: sorted(set(m)) for r, m in got.items() if r not in allowed}
    assert not bad, f"{room} imports {bad}"


def test_counting_and_tracking_never_import_the_renderer():
    got = _room_imports()
    for room in ("vision.count", "vision.track"):
        assert "vision.render" not in got.get(room, {}), got[room]


@pytest.mark.parametrize("room", sorted(EXPERIMENT_ROOMS))
def test_each_experiments_room_imports_only_the_rooms_before_it(room):
    got = _room_imports().get(room, {})
    bad = {
        r: sorted(set(m))
        for r, m in got.items()
        if r.startswith("experiments") and r not in EXPERIMENT_ROOMS[room]
    }
    assert not bad, f"{room} imports {bad}"
    assert "serve" not in got and "cli" not in got, f"{room} imports {sorted(got)}"


def test_nothing_imports_the_cli_and_only_the_cli_imports_serve():
    for room, rooms in _room_imports().items():
        if room != "cli":
            assert "cli" not in rooms, f"{room} imports the cli: {rooms['cli']}"
            if room != "serve":
                assert "serve" not in rooms, f"{room} imports serve: {rooms['serve']}"


def test_no_two_modules_import_each_other_even_for_type_checkers():
    # engine <-> snapshot was such a pair: a TYPE_CHECKING import is still an arrow
    pairs = []
    for path in SRC.rglob("*.py"):
        tree = ast.parse(path.read_text(encoding="utf-8"))
        mods = {n.module for n in ast.walk(tree) if isinstance(n, ast.ImportFrom) and n.module}
        me = _module(path)
        for m in mods:
            p = SRC.parent / (m.replace(".", "/") + ".py")
            if m.startswith(me + ".") or me.startswith(m + "."):
                continue  # a package and its own modules (its face)
            if p.is_file() and p != path:
                back = ast.parse(p.read_text(encoding="utf-8"))
                if any(isinstance(n, ast.ImportFrom) and n.module == me for n in ast.walk(back)):
                    pairs.append(tuple(sorted((me, m))))
    assert not sorted(set(pairs))
