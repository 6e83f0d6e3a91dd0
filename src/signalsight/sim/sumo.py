"""Choosing and starting the SUMO connection, in one place.

libsumo (in-process, fast) is the default; only one libsumo simulation can run per process, so
parallel runs use a process pool. Nothing is imported at module import time.
"""

from __future__ import annotations

from types import ModuleType

__all__ = ["import_libsumo"]


def import_libsumo() -> ModuleType:
    """The libsumo module, or a one-line RuntimeError saying how to get it."""
    try:
        import libsumo
    except ImportError as exc:  # pragma: no cover - depends on the install
        raise RuntimeError(
            f"SUMO is not importable ({exc}): expected the libsumo package, "
            "install it with: pip install eclipse-sumo libsumo sumolib"
        ) from exc
    return libsumo
