"""What produced a result: the command, package versions, Python and platform.

Every result file the project writes records this, so that a number can be traced and reproduced.
"""

from __future__ import annotations

import platform
import sys
from collections.abc import Sequence
from importlib import metadata
from typing import Any

__all__ = ["PACKAGES", "package_versions", "provenance"]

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
    """The command line (``sys.argv`` unless given), package versions, Python and platform."""
    return {
        "command": " ".join(["signalsight", *(argv if argv is not None else sys.argv[1:])]),
        "versions": package_versions(),
        "python": platform.python_version(),
        "platform": platform.platform(),
    }
