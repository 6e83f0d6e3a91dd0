"""Every controller by name: what it is, what it needs, and how it is built for a junction.

``--controller NAME`` and the help texts come from :data:`CONTROLLERS`. Each entry has a *kind*:
``baseline`` (what practitioners run: fixed-time plans, SUMO's actuated and delay-based logics,
max-pressure), ``paper`` (the paper's smart controller) or ``ours`` (the camera controllers
beyond the paper: look-ahead and SOTL). Controllers we write are built by a
factory from a :class:`ControllerContext`; SUMO's own logics have ``sumo_logic`` set and are run
by SUMO (see :mod:`signalsight.sim.programs`), the guard checking what they show.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any

from signalsight.control.controllers import (
    Controller,
    FixedTimeController,
    MaxPressureConfig,
    MaxPressureController,
    WebsterConfig,
    WebsterController,
)
from signalsight.control.eventlog import NULL_LOG, EventLog
from signalsight.control.junction import GREEN_CHARS, Junction
from signalsight.control.lookahead import LookaheadConfig, LookaheadController
from signalsight.control.sotl import SotlConfig, SotlController
from signalsight.control.timing import TimingRules
from signalsight.sim.programs import ActuatedParams, DelayBasedParams

__all__ = [
    "CONTROLLERS",
    "ControllerContext",
    "ControllerSpec",
    "controller_help",
    "controller_names",
    "get_controller",
]


@dataclass(frozen=True)
class ControllerContext:
    """What a controller factory may use: the junction and the run's settings, no simulator.

    Attributes:
        junction: stages, clearances, conflicts, lanes.
        rules: green and cycle bounds.
        fixed_greens_s: the scenario's fixed plan (the paper's Tables III/IV on the rings, the
            junction's own program elsewhere).
        demand_greens_s: one Webster plan from the scenario's demand.
        qmax_veh_h: saturation flow of one lane.
        formula: the smart controller's cycle formula.
        tick_s: the control tick.
        log: the run's event log.
        options: the controller's own options (``--controller-option KEY=VALUE``).
        decision_s: a green may end only every this many seconds (a rule set's decision step,
            RESCO's 10 s); ``None``: at any tick.
        rule_set: the run's rule set; under ``resco`` a controller's defaults are RESCO's own
            settings where it has them (max-pressure counts the stopped vehicles).
    """

    junction: Junction
    rules: TimingRules
    fixed_greens_s: tuple[float, ...]
    demand_greens_s: tuple[float, ...]
    qmax_veh_h: float
    formula: str = "paper"
    tick_s: float = 0.2
    log: EventLog = NULL_LOG
    options: Mapping[str, Any] = field(default_factory=dict)
    decision_s: float | None = None
    rule_set: str = "paper"


@dataclass(frozen=True)
class ControllerSpec:
    """One controller of the registry.

    Attributes:
        name: what ``--controller`` takes.
        kind: ``baseline``, ``paper`` or ``ours``.
        description: one line for ``--help`` and the README.
        make: builds our controller (``None`` for SUMO's logics).
        sumo_logic: ``actuated`` or ``delay_based``: SUMO runs the junction's stages with it.
        needs_queues: reads ``Measurements.queue_veh``.
        camera_input: what it reads under ``--sensor vision``; ``None``: it cannot take camera
            input (SUMO's delay-based logic reads its own lane-area detectors).
        options: the options it takes, with defaults.
    """

    name: str
    kind: str
    description: str
    make: Callable[[ControllerContext], Controller] | None = None
    sumo_logic: str | None = None
    needs_queues: bool = False
    camera_input: str | None = "stop-line counts"
    options: Mapping[str, Any] = field(default_factory=dict)

    def check_options(self, options: Mapping[str, Any]) -> None:
        """Raise a one-line ``ValueError`` for an option the controller does not have."""
        unknown = sorted(set(options) - set(self.options))
        if unknown:
            raise ValueError(
                f"controller {self.name!r} has no option {unknown[0]!r}: expected one of "
                f"{', '.join(self.options) or 'none'}"
            )

    def params(self, options: Mapping[str, Any]) -> ActuatedParams | DelayBasedParams:
        """SUMO parameters of a SUMO logic from ``options``."""
        self.check_options(options)
        merged = {**self.options, **options}
        if self.sumo_logic == "actuated":
            return ActuatedParams(**merged)
        return DelayBasedParams(**merged)


def _fixed(ctx: ControllerContext) -> Controller:
    return FixedTimeController(ctx.fixed_greens_s, tick_s=ctx.tick_s)


def _webster_fixed(ctx: ControllerContext) -> Controller:
    return FixedTimeController(ctx.demand_greens_s, tick_s=ctx.tick_s)


def _smart(ctx: ControllerContext, **repairs: Any) -> Controller:
    j = ctx.junction
    roads = tuple(j.critical_lanes(k) for k in range(j.n_stages))
    return WebsterController(
        WebsterConfig(
            roads=roads,
            initial_greens_s=ctx.fixed_greens_s,
            qmax_veh_h=ctx.qmax_veh_h,
            formula=ctx.formula,
            rules=ctx.rules,
            lost_time_s=j.lost_time_s,
            lane_shares=j.stage_shares(),
            **repairs,
        ),
        tick_s=ctx.tick_s,
        log=ctx.log,
    )


def _smart_demand(ctx: ControllerContext) -> Controller:
    return _smart(
        ctx,
        demand=True,
        smoothing=float(_option(ctx, "smoothing", 0.5)),
        measure_qmax=bool(_option(ctx, "measure_qmax", True)),
    )


def stage_movements(junction: Junction) -> tuple[tuple[tuple[str, str], ...], ...]:
    """Per stage, the ``(incoming, outgoing)`` lane pairs of its green links."""
    out = []
    for stage in junction.stages:
        pairs = [
            (a, b)
            for c, a, b in zip(
                stage.green, junction.link_lanes, junction.link_out_lanes, strict=True
            )
            if c in GREEN_CHARS and a
        ]
        out.append(tuple(dict.fromkeys(pairs)))
    return tuple(out)


def _max_pressure(ctx: ControllerContext) -> Controller:
    resco = ctx.rule_set == "resco"  # RESCO's own max-pressure settings are the defaults there
    hold = ctx.options.get("hold_s")
    hold = ctx.rules.min_green_s if hold is None else float(hold)
    top = ctx.options.get("max_green_s")
    return MaxPressureController(
        MaxPressureConfig(
            stage_movements(ctx.junction),
            hold_s=hold,
            max_green_s=None if top is None else float(top),
            queue=str(_option(ctx, "queue", "stopped" if resco else "vehicles")),
            downstream=_option(ctx, "downstream", not resco),
        )
    )


def stage_approach_lanes(junction: Junction) -> tuple[tuple[str, ...], ...]:
    """Per stage, the approach lanes its green serves."""
    return tuple(
        tuple(dict.fromkeys(a for a, _ in movements)) for movements in stage_movements(junction)
    )


def _option(ctx: ControllerContext, key: str, default: Any) -> Any:
    value = ctx.options.get(key)
    return default if value is None else value


def stage_served_lanes(junction: Junction) -> tuple[tuple[str, ...], ...]:
    """Per stage, the approach lanes it discharges at saturation: its critical lanes (a lane
    with a protected link in the stage, or one only ever permitted). A lane that is permitted
    here but protected in another stage (a left-turn lane beside the oncoming through traffic)
    is not: its vehicles mostly wait for their protected stage. A stage with no such lane keeps
    all its approach lanes."""
    every = stage_approach_lanes(junction)
    return tuple(junction.critical_lanes(k) or every[k] for k in range(junction.n_stages))


def _lookahead(ctx: ControllerContext) -> Controller:
    j = ctx.junction
    return LookaheadController(
        LookaheadConfig(
            stage_served_lanes(j),
            tuple(s.amber_s + s.all_red_s for s in j.stages),
            min_green_s=float(_option(ctx, "min_green_s", ctx.rules.min_green_s)),
            max_green_s=float(_option(ctx, "max_green_s", ctx.rules.max_green_s)),
            headway_s=float(_option(ctx, "headway_s", 3600.0 / ctx.qmax_veh_h)),
            start_lost_s=float(_option(ctx, "start_lost_s", 2.0)),
            order=str(_option(ctx, "order", "free")),
            max_wait_s=float(_option(ctx, "max_wait_s", 120.0)),
            inputs=str(_option(ctx, "inputs", "cameras")),
            predict_s=float(_option(ctx, "predict_s", 0.0)),
            stop_s=float(_option(ctx, "stop_s", 0.0)),
            decision_s=ctx.decision_s,
        )
    )


def _sotl(ctx: ControllerContext) -> Controller:
    return SotlController(
        SotlConfig(
            stage_approach_lanes(ctx.junction),
            theta=float(_option(ctx, "theta", 40.0)),
            mu=int(_option(ctx, "mu", 3)),
            r_m=float(_option(ctx, "r_m", 25.0)),
            min_green_s=float(_option(ctx, "min_green_s", ctx.rules.min_green_s)),
        )
    )


CONTROLLERS: dict[str, ControllerSpec] = {
    spec.name: spec
    for spec in (
        ControllerSpec(
            "fixed",
            "baseline",
            "fixed-time: the paper's Tables III/IV on the rings, the junction's own program "
            "elsewhere",
            make=_fixed,
            camera_input="nothing",
        ),
        ControllerSpec(
            "webster-fixed",
            "baseline",
            "one Webster (1958) plan from the scenario's demand, held for the whole run",
            make=_webster_fixed,
            camera_input="nothing",
        ),
        ControllerSpec(
            "smart",
            "paper",
            "the paper's adaptive Webster: flows over each stage's amber-to-green window",
            make=_smart,
        ),
        ControllerSpec(
            "smart-demand",
            "ours",
            "the paper's Webster repaired: demand (crossings + change of the vehicles in view), "
            "a smoothed flow ratio, the saturation flow from the discharge headways seen",
            make=_smart_demand,
            needs_queues=True,
            camera_input="stop-line counts, vehicles in view, queues",
            options={"smoothing": 0.5, "measure_qmax": True},
        ),
        ControllerSpec(
            "actuated",
            "baseline",
            "SUMO's gap-based actuated logic on the junction's stages (cameras: virtual loops)",
            sumo_logic="actuated",
            camera_input="virtual loops",
            options={
                "max_gap_s": 3.0,
                "detector_gap_s": 2.0,
                "passing_time_s": 1.9,
                "min_green_s": None,
                "max_green_s": None,
            },
        ),
        ControllerSpec(
            "delay-based",
            "baseline",
            "SUMO's delay_based logic on the junction's stages (its own lane-area detectors)",
            sumo_logic="delay_based",
            camera_input=None,
            options={
                "detector_range_m": 100.0,
                "min_time_loss_s": 1.0,
                "min_green_s": None,
                "max_green_s": None,
            },
        ),
        ControllerSpec(
            "max-pressure",
            "baseline",
            "Varaiya's max-pressure on the vehicles in view (80 m) of each approach and exit lane",
            make=_max_pressure,
            needs_queues=True,
            camera_input="vehicles in view",
            options={"hold_s": None, "max_green_s": None, "queue": None, "downstream": None},
        ),
        ControllerSpec(
            "lookahead",
            "ours",
            "schedule-driven look-ahead (after Surtrac): the greens that delay the queued and "
            "approaching vehicles in view least",
            make=_lookahead,
            needs_queues=True,
            camera_input="queues and approaching vehicles",
            options={
                "min_green_s": None,
                "max_green_s": None,
                "headway_s": None,
                "start_lost_s": 2.0,
                "order": "free",
                "max_wait_s": 120.0,
                "inputs": "cameras",
                "predict_s": 0.0,
                "stop_s": 0.0,
            },
        ),
        ControllerSpec(
            "sotl",
            "ours",
            "self-organising lights, SOTL-platoon (Gershenson; Cools et al.) on the vehicles in "
            "view",
            make=_sotl,
            needs_queues=True,
            camera_input="queues and approaching vehicles",
            options={"theta": 40.0, "mu": 3, "r_m": 25.0, "min_green_s": None},
        ),
    )
}


def controller_names() -> tuple[str, ...]:
    return tuple(CONTROLLERS)


def get_controller(name: str) -> ControllerSpec:
    """The registry entry of ``name``.

    Raises:
        ValueError: an unknown name (the message lists the known ones).
    """
    spec = CONTROLLERS.get(name)
    if spec is None:
        raise ValueError(f"unknown controller {name!r}: expected one of {', '.join(CONTROLLERS)}")
    return spec


def controller_help() -> str:
    return "; ".join(f"'{s.name}' ({s.kind}): {s.description}" for s in CONTROLLERS.values())
