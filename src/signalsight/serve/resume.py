"""Restarting a simulated site where it stopped: SUMO's saved state beside the store.

At every stored interval the engine saves SUMO's state (``simulation.saveState``) next to the
database, ``DB.sumo-state-<t>.xml``, then a note of it, ``DB.resume.json`` (the time, the file,
the configuration, the run; written to a temporary file and renamed), and only then removes the
state before it: a kill at any moment leaves a note and the state it names whole. A service
started again on the same database and configuration loads that state (``loadState``) and goes
on from its time: the stored history and the signal continue instead of starting again from the
begin time. The lights it finds are cleared by the
guard before anything else is shown (:meth:`~signalsight.control.signal.SignalSequencer.resume`).
"""

from __future__ import annotations

import json
import math
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any

__all__ = ["Resume", "find_resume", "save_resume"]


@dataclass(frozen=True)
class Resume:
    """Where a restarted simulated site goes on from."""

    t_s: float
    state: Path
    run_id: int


def _note(db: str) -> Path:
    return Path(f"{db}.resume.json")


def _identity(config: Any) -> dict[str, Any]:
    return {"config": str(config.source), "name": config.name}


def find_resume(db: str, config: Any, end_s: float) -> Resume | None:
    """The saved state of an earlier run of ``config`` on this database, if one is there, whole
    and before the end; ``None`` otherwise (a first start, an in-memory store, another site)."""
    if db == ":memory:" or config.sumo is None:
        return None
    note = _note(db)
    try:
        data = json.loads(note.read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return None
    if not isinstance(data, dict) or data.get("site") != _identity(config):
        return None
    t_s = data.get("t_s")
    if not isinstance(t_s, (int, float)) or not math.isfinite(t_s) or t_s >= end_s:
        return None
    state = note.with_name(str(data.get("state", "")))
    if not data.get("state") or not state.is_file():
        return None
    return Resume(float(t_s), state, int(data.get("run_id", 0)))


def save_resume(db: str, config: Any, site: Any, t_s: float, run_id: int) -> None:
    """SUMO's state now and its note, each replaced whole (a temporary file, then a rename)."""
    if db == ":memory:":
        return
    note = _note(db)
    state = note.with_name(f"{Path(db).name}.sumo-state-{t_s:.1f}.xml")
    site.save_state(state)
    tmp_note = note.with_name(note.name + ".tmp")
    body = {"site": _identity(config), "t_s": t_s, "run_id": run_id, "state": state.name}
    tmp_note.write_text(json.dumps(body) + "\n", encoding="utf-8")
    os.replace(tmp_note, note)
    for old in note.parent.glob(f"{Path(db).name}.sumo-state-*.xml"):
        if old != state:
            old.unlink(missing_ok=True)
