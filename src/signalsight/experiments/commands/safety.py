"""Reading a run's event log for ``signalsight log show``: the events of some kinds
(:func:`read_log`) and one line per event (:func:`summarize_event`)."""

from __future__ import annotations

import json
from pathlib import Path
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from signalsight.control.eventlog import EventRead

__all__ = ["read_log", "summarize_event"]

_SUMMARY_SKIP = {"seq", "t_s", "kind", "wall_utc"}


def _rounded(value: Any) -> Any:
    if isinstance(value, float):
        return round(value, 2)
    if isinstance(value, dict):
        return {k: _rounded(v) for k, v in value.items()}
    if isinstance(value, list):
        return [_rounded(v) for v in value]
    return value


def summarize_event(event: dict[str, Any], width: int = 100) -> str:
    """One line for an event: its fields as ``key=value``, the plan (greens, cycle) first.

    >>> summarize_event({"seq": 1, "t_s": 2.0, "kind": "plan", "road": 0, "flows_veh_h": [1/3]})
    'road=0 flows_veh_h=[0.33]'
    """
    parts = []
    ordered = sorted(event.items(), key=lambda kv: kv[0] != "plan")
    for key, value in ordered:
        if key in _SUMMARY_SKIP:
            continue
        if key == "plan" and isinstance(value, dict):
            greens = ", ".join(f"{g:.1f}" for g in value.get("greens_s", []))
            parts.append(f"plan=[{greens}] cycle={value.get('cycle_s', 0):.1f}")
            continue
        if key in ("config", "scenario") and isinstance(value, dict):
            value = {k: v for k, v in value.items() if not isinstance(v, (dict, list))}
        if isinstance(value, float):
            text = f"{value:.3f}"
        elif isinstance(value, (dict, list)):
            text = json.dumps(_rounded(value), separators=(",", ":"))
        else:
            text = str(value)
        parts.append(f"{key}={text}")
    line = " ".join(parts)
    return line if len(line) <= width else line[: width - 1] + "…"


def _parse_kinds(text: str | None) -> list[str] | None:
    if text is None:
        return None
    kinds = [k.strip() for k in text.split(",") if k.strip()]
    if not kinds:
        raise ValueError(f"--kind expects names like 'plan,fault,refusal', got {text!r}")
    return kinds


def read_log(run: Path, kind: str | None = None) -> EventRead:
    """The events of the log ``run`` (a ``.jsonl`` file or a run directory), only the kinds in
    the comma list ``kind`` when given: :func:`~signalsight.control.eventlog.read_events`."""
    from signalsight.control.eventlog import read_events

    return read_events(run, kinds=_parse_kinds(kind))
