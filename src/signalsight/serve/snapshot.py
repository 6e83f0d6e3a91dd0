"""The snapshot of a live junction the API reads: a plain dict built after each tick."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any, Protocol

from signalsight.control.controllers import FIXED_PLAN, FixedTimeController, WebsterController
from signalsight.control.state import Interval
from signalsight.serve.config import ServeConfig

__all__ = ["LiveView", "build_snapshot", "planned_greens_s", "timeline_of"]


class LiveView(Protocol):
    """What a snapshot is read from: the engine (:class:`signalsight.serve.engine.LiveJunction`)
    as this module sees it, so that the arrow runs one way (engine imports snapshot)."""

    config: ServeConfig
    site: Any
    t_s: float
    run_id: int
    speed: float
    behind_s: float
    finished: bool
    error: str | None
    operator_plan: list[float] | None
    _queues: dict[str, int]
    _totals: dict[str, int]
    _interval: dict[str, int]
    _interval_start: float
    _tick_summary: dict[str, Any]
    _control_summary: dict[str, Any]


def _plan_of(controller: Any) -> tuple[list[float] | None, list[float] | None]:
    """The controller's plan in force and its next one, where it has plans."""
    inner = getattr(controller, "controller", controller)
    if isinstance(inner, FixedTimeController):
        return list(inner.greens_s), list(inner.greens_s)
    nxt = getattr(inner, "next_greens_s", None)
    if nxt is None:
        return None, None
    config = getattr(inner, "config", None)
    current = getattr(config, "initial_greens_s", None)
    history = getattr(inner, "history", [])
    if history and history[-1].plan is not None:
        current = list(history[-1].plan.greens_s)
    return (None if current is None else list(current)), [float(g) for g in nxt]


def planned_greens_s(
    controller: Any, guard: Any, fallback_greens_s: tuple[float, ...]
) -> tuple[float, ...] | None:
    """Per stage the green the lights will most likely get (SPaT's ``likelyTime``): the
    guard's fallback plan while it runs, a fixed-time plan, the smart controller's plan for the
    cycle under way; ``None`` for a controller that decides green by green."""
    if guard.in_fallback:
        return tuple(fallback_greens_s)
    inner = getattr(controller, "controller", controller)
    if isinstance(inner, FixedTimeController):
        return inner.greens_s
    if isinstance(inner, WebsterController):
        if inner.mode == FIXED_PLAN:
            return tuple(inner.config.fixed_plan_s)
        return inner.next_greens_s
    return None


def _controller_kind(name: str) -> str:
    from signalsight.sim.controllers import get_controller

    try:
        return get_controller(name).kind
    except ValueError:
        return "?"


def build_snapshot(engine: LiveView) -> dict[str, Any]:
    """The state the API answers: signal, plan, controller, health, counts, cameras."""
    site = engine.site
    seq = site.sequencer
    s = seq.state
    guard = seq.guard
    current, nxt = _plan_of(site.watched)
    lanes = site.health.lane_status
    spec_kind = _controller_kind(site.controller_name)
    return {
        "t_s": round(engine.t_s, 3),
        "run_id": engine.run_id,
        "mode": site.kind,
        "speed": engine.speed,
        "behind_s": round(engine.behind_s, 2),
        "finished": engine.finished,
        "error": engine.error,
        "junction": {
            "name": engine.config.name,
            "tls_id": site.junction.name,
            "stages": [
                {
                    "index": k,
                    "green": st.green,
                    "amber_s": st.amber_s,
                    "all_red_s": st.all_red_s,
                }
                for k, st in enumerate(site.junction.stages)
            ],
            "lanes": list(site.lanes),
        },
        "signal": {
            "stage": s.stage,
            "interval": s.interval.value,
            "since_s": round(s.since_s, 3),
            "elapsed_s": round(max(engine.t_s - s.since_s, 0.0), 3),
            "links": guard.last_links,
            "next_stage": s.target(site.junction.n_stages)
            if s.interval is not Interval.GREEN
            else None,
        },
        "controller": {
            "name": site.controller_name,
            "kind": spec_kind,
            "mode": getattr(getattr(site.watched, "controller", None), "mode", None),
        },
        "plan": {
            "current_greens_s": current,
            "next_greens_s": nxt,
            "source": "operator" if engine.operator_plan is not None else "controller",
        },
        "fallback": guard.in_fallback,
        "guard": {"refusals": len(guard.refusals), "faults": len(guard.faults)},
        "health": {
            "lanes": {
                lane: {"healthy": h.healthy, "faults": sorted(h.faults), "since_s": h.since_s}
                for lane, h in lanes.items()
            },
            "cameras": site.camera_health(),
        },
        "queues_veh": dict(engine._queues),
        "counts_since_start": dict(engine._totals),
        "interval": {"start_s": round(engine._interval_start, 3), "counts": dict(engine._interval)},
        "cameras": list(site.camera_names),
        "control": {"tick_ms": engine._tick_summary, "without_cameras_ms": engine._control_summary},
    }


def timeline_of(transitions: Sequence[Any], t_now: float, cycles: int = 3) -> dict[str, Any]:
    """The signal's states over the last ``cycles`` cycles (a cycle starts at stage 0's green),
    oldest first: ``transitions`` are the sequencer's (``t_s``, ``state``) records, or
    ``(t_s, stage, interval)`` tuples (what the control process sends the API)."""
    rows = [
        (x.t_s, x.state.stage, x.state.interval.value) if hasattr(x, "state") else tuple(x)
        for x in transitions
    ]
    starts = [
        i for i, (_, stage, interval) in enumerate(rows) if stage == 0 and interval == "green"
    ]
    first = starts[-cycles] if len(starts) >= cycles else 0
    return {
        "t_s": round(t_now, 3),
        "transitions": [
            {"t_s": round(t, 3), "stage": stage, "interval": interval}
            for t, stage, interval in rows[first:]
        ],
    }
