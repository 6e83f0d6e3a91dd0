"""``vision/`` sees pixels only: it imports nothing of SUMO, ``sim/`` or ``experiments/``.

DESIGN.md's one-way arrows, held on the source (every import statement, including those inside
functions, and ``importlib.import_module`` calls with a literal name) and at run time (the vision
modules import with SUMO's Python packages missing).
"""

import ast
import subprocess
import sys
from pathlib import Path

import pytest

import signalsight.vision

VISION_DIR = Path(signalsight.vision.__file__).parent
FORBIDDEN = ("signalsight.sim", "signalsight.experiments", "signalsight.cli")
SUMO_PACKAGES = ("libsumo", "traci", "sumolib")
VISION_MODULES = sorted(VISION_DIR.rglob("*.py"))


def _package_of(path: Path) -> list[str]:
    """The dotted package holding ``path`` (``signalsight.vision.detect`` for detect/base.py)."""
    return ["signalsight", "vision", *path.relative_to(VISION_DIR).parent.parts]


def imported_names(source: str, package: list[str]) -> list[tuple[int, str]]:
    """Every module name ``source`` imports (absolute, relative ones resolved), with its line."""
    names: list[tuple[int, str]] = []
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, ast.Import):
            names.extend((node.lineno, alias.name) for alias in node.names)
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package[: len(package) - node.level + 1]
                module = ".".join([*base, *([node.module] if node.module else [])])
            else:
                module = node.module or ""
            names.append((node.lineno, module))
            # ``from signalsight import sim`` names the package in the alias
            names.extend((node.lineno, f"{module}.{alias.name}") for alias in node.names)
        elif isinstance(node, ast.Call):
            func = node.func
            called = func.attr if isinstance(func, ast.Attribute) else getattr(func, "id", "")
            if called in ("import_module", "__import__") and node.args:
                arg = node.args[0]
                if isinstance(arg, ast.Constant) and isinstance(arg.value, str):
                    names.append((node.lineno, arg.value))
    return names


def _forbidden(name: str) -> bool:
    return any(name == f or name.startswith(f + ".") for f in (*FORBIDDEN, *SUMO_PACKAGES))


@pytest.mark.parametrize(
    ("source", "found"),
    [
        pytest.param("import numpy\n", [], id="allowed"),
        pytest.param("import libsumo\n", ["libsumo"], id="libsumo"),
        pytest.param("import traci.constants as tc\n", ["traci.constants"], id="traci-submodule"),
        pytest.param(
            "def f():\n    from signalsight.sim.cameras import road_scene\n",
            ["signalsight.sim.cameras", "signalsight.sim.cameras.road_scene"],
            id="inside-a-function",
        ),
        pytest.param("from signalsight import sim\n", ["signalsight.sim"], id="package-alias"),
        pytest.param("from ... import experiments\n", ["signalsight.experiments"], id="relative"),
        pytest.param(
            "import importlib\nimportlib.import_module('sumolib.net')\n",
            ["sumolib.net"],
            id="import-module-call",
        ),
        pytest.param("from signalsight.simulator import x\n", [], id="prefix-is-not-a-match"),
    ],
)
def test_the_checker_finds_forbidden_imports(source, found):
    package = ["signalsight", "vision", "detect"]
    assert [n for _, n in imported_names(source, package) if _forbidden(n)] == found


def test_vision_has_modules_to_check():
    names = {p.relative_to(VISION_DIR).as_posix() for p in VISION_MODULES}
    assert {"pipeline.py", "render/renderer.py", "count/lane_counter.py"} <= names
    assert {"track/tracker.py", "calibration/files.py"} <= names
    assert {"detect/base.py", "camera/pinhole.py", "io/stream.py", "approach/view.py"} <= names


@pytest.mark.parametrize(
    "path", VISION_MODULES, ids=[p.relative_to(VISION_DIR).as_posix() for p in VISION_MODULES]
)
def test_vision_module_imports_no_sumo_sim_or_experiments(path):
    source = path.read_text(encoding="utf-8")
    bad = [
        f"line {line}: {name}"
        for line, name in imported_names(source, _package_of(path))
        if _forbidden(name)
    ]
    assert not bad, f"{path.relative_to(VISION_DIR)} imports {bad}"


def test_vision_imports_without_sumo_installed():
    code = (
        "import sys\n"
        "for name in ('libsumo', 'sumolib', 'traci'):\n"
        "    sys.modules[name] = None\n"
        "import signalsight.vision.pipeline, signalsight.vision.render, signalsight.vision.count\n"
        "import signalsight.vision.track, signalsight.vision.detect, signalsight.vision.io\n"
        "import signalsight.vision.sensor, signalsight.vision.camera, signalsight.vision.approach\n"
        "import signalsight.vision.calibration\n"
        "leaked = sorted(m for m in sys.modules if m.startswith(('signalsight.sim', "
        "'signalsight.experiments')))\n"
        "assert not leaked, leaked\n"
    )
    done = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, timeout=300, check=False
    )
    assert done.returncode == 0, done.stderr
