"""Choosing and starting the SUMO connection, in one place.

libsumo (in-process, fast) is the default; only one libsumo simulation can run per process, so
parallel runs use a process pool. Nothing is imported at module import time.
"""

from __future__ import annotations

import os
from types import ModuleType

__all__ = ["import_libsumo"]

#: set to ``traci`` to run SUMO through TraCI (a separate process) instead of libsumo: the way
#: to run on a SUMO that has no libsumo wheel, such as 1.9.2, the version RESCO's figures came from
SUMO_API_ENV = "SIGNALSIGHT_SUMO_API"


def import_libsumo() -> ModuleType:
    """The libsumo module (or TraCI's, when :data:`SUMO_API_ENV` is ``traci``), or a one-line
    RuntimeError saying how to get it."""
    if os.environ.get(SUMO_API_ENV, "libsumo") == "traci":
        import traci

        try:  # SUMO's own schemas, not a web lookup (an old SUMO wants SUMO_HOME for them)
            import sumo

            os.environ.setdefault("SUMO_HOME", str(sumo.SUMO_HOME))
        except ImportError:
            pass
        return traci
    try:
        import libsumo
    except ImportError as exc:  # pragma: no cover - depends on the install
        raise RuntimeError(
            f"SUMO is not importable ({exc}): expected the libsumo package, "
            "install it with: pip install eclipse-sumo libsumo sumolib"
        ) from exc
    return libsumo
