"""What produced a result: the command, package versions, Python and platform.

Every result file the project writes records this, so that a number can be traced and reproduced.
"""

from __future__ import annotations

import functools
import hashlib
import os
import platform
import sys
from collections.abc import Sequence
from importlib import metadata
from pathlib import Path
from typing import Any

__all__ = [
    "PACKAGES",
    "build_identity",
    "model_hash",
    "package_versions",
    "provenance",
    "source_hash",
]

PACKAGES = ("signalsight", "eclipse-sumo", "libsumo", "sumolib", "numpy", "scipy")


def package_versions(packages: Sequence[str] = PACKAGES) -> dict[str, str | None]:
    """Installed version of each package (``None`` when it is not installed)."""
    versions: dict[str, str | None] = {}
    for pkg in packages:
        try:
            versions[pkg] = metadata.version(pkg)
        except metadata.PackageNotFoundError:
            versions[pkg] = None
    return versions


def provenance(argv: Sequence[str] | None = None) -> dict[str, Any]:
    """The command line (``sys.argv`` unless given), package versions, Python and platform (and
    the SUMO a run through TraCI used, where it is not the wheels')."""
    out = {
        "command": " ".join(["signalsight", *(argv if argv is not None else sys.argv[1:])]),
        "versions": package_versions(),
        "python": platform.python_version(),
        "platform": platform.platform(),
    }
    return {**out, **_other_sumo()}


@functools.cache
def source_hash() -> str:
    """SHA-256 (first 16 hex digits) of the installed package's source: every ``.py`` file under
    ``signalsight/`` with its relative path. It changes with any change to the code, in a git
    checkout or an installed wheel alike (a git revision would miss uncommitted edits)."""
    root = Path(__file__).resolve().parent
    h = hashlib.sha256()
    for path in sorted(root.rglob("*.py")):
        if "__pycache__" in path.parts:
            continue
        h.update(path.relative_to(root).as_posix().encode())
        h.update(b"\0")
        h.update(path.read_bytes())
        h.update(b"\0")
    return h.hexdigest()[:16]


@functools.cache
def model_hash(path: str | None = None) -> str:
    """SHA-256 (first 16 hex digits) of a detector model file (default: the bundled one)."""
    if path is None:
        from signalsight.vision.detect import default_model_path

        model = default_model_path()
    else:
        model = Path(path)
    if not model.is_file():
        return "missing"
    return hashlib.sha256(model.read_bytes()).hexdigest()[:16]


def build_identity(*, vision: bool = False) -> dict[str, Any]:
    """What made a stored result, for result stores' keys: the package version, a hash of its
    source, SUMO's versions and, for a run through the cameras, the bundled model's hash."""
    versions = package_versions(("signalsight", "eclipse-sumo", "libsumo", "sumolib"))
    out: dict[str, Any] = {"versions": versions, "source": source_hash()}
    out.update(_other_sumo())
    if vision:
        out["model"] = model_hash()
    return out


def _other_sumo() -> dict[str, str]:
    """Under TraCI (another SUMO than the wheels'), that SUMO's own version; else nothing."""
    from signalsight.sim.sumo import SUMO_API_ENV

    if os.environ.get(SUMO_API_ENV) != "traci":
        return {}
    return {"sumo_api": "traci", "sumo": sumo_binary_version()}


@functools.cache
def sumo_binary_version() -> str:
    """The first line of ``sumo --version`` of the binary runs use (e.g. an older SUMO's through
    TraCI), or ``unknown``."""
    import subprocess

    from signalsight.sim.network import sumo_binary

    try:
        out = subprocess.run(
            [sumo_binary("sumo"), "--version"], capture_output=True, text=True, timeout=60
        ).stdout
    except (OSError, RuntimeError, subprocess.SubprocessError):
        return "unknown"
    return next((line.strip() for line in out.splitlines() if line.strip()), "unknown")
