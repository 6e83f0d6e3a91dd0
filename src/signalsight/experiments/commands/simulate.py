"""One scenario under one controller: the paper's rings or any SUMO junction.

:func:`scenario_from_options` turns the ``simulate`` options into a scenario (a paper group, any
ring amounts, a ``.sumocfg``, or net + routes), :func:`simulate_one` runs it and returns the row
the command prints. Rows of the rings keep the reproduction's keys
(:func:`~signalsight.experiments.paper.reproduce.row_for`); rows of a net have the per-vehicle
metrics.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

from signalsight.experiments.paper.groups import PaperGroup, find_group
from signalsight.sim.netscenario import NetScenario, open_net_scenario
from signalsight.sim.runner import RunConfig, RunResult, run
from signalsight.sim.scenario import RingScenario

__all__ = [
    "NET_ROW_KEYS",
    "ScenarioChoice",
    "SimulateOptions",
    "SimulateRun",
    "net_row",
    "scenario_from_options",
    "simulate_from_options",
    "simulate_one",
]

DEFAULT_NET_QMAX_VEH_H = 1800.0  # saturation flow of one lane, the usual planning value

NET_ROW_KEYS = (
    "scenario",
    "controller",
    "sensor",
    "seed",
    "duration_s",
    "vehicles_departed",
    "vehicles_arrived",
    "mean_time_loss_s",
    "p95_time_loss_s",
    "mean_waiting_time_s",
    "mean_stops",
    "mean_speed_kmh",
    "throughput_veh_h",
    "guard_violations",
    "service_overrides",
    "wall_s",
)


@dataclass(frozen=True)
class ScenarioChoice:
    """What ``simulate`` was asked to run."""

    scenario: RingScenario | NetScenario
    group: PaperGroup | None = None

    @property
    def is_ring(self) -> bool:
        return isinstance(self.scenario, RingScenario)

    @property
    def title(self) -> str:
        s = self.scenario
        if isinstance(s, RingScenario):
            return f"{s.left}/{s.right} vehicles"
        return f"{s.name} ({s.begin_s:g}-{s.end_s:g} s)"


def scenario_from_options(
    *,
    group: str | None = None,
    left: int | None = None,
    right: int | None = None,
    sumocfg: Path | None = None,
    net: Path | None = None,
    routes: Sequence[Path] = (),
    additional: Sequence[Path] = (),
    tls: str | None = None,
    begin: float | None = None,
    end: float | None = None,
    warmup: float = 0.0,
    duration: float | None = None,
) -> ScenarioChoice:
    """The scenario the options name.

    Raises:
        ValueError: options of two scenario kinds mixed, a ring without amounts, a net without
            routes, a missing or unparsable file, ``begin >= end``.
    """
    ring_given = group is not None or left is not None or right is not None
    net_given = sumocfg is not None or net is not None
    if ring_given and net_given:
        raise ValueError(
            "give either a ring scenario (--group, --left/--right) or a SUMO net "
            "(--sumocfg, --net), not both"
        )
    if not net_given:
        if routes or additional or tls is not None or begin is not None or end is not None:
            raise ValueError(
                "--routes, --additional, --tls, --begin and --end need --net or --sumocfg"
            )
        paper_group = None
        if group is not None:
            paper_group = find_group(group)
            if left is not None or right is not None:
                raise ValueError("give either --group or --left/--right, not both")
            left, right = paper_group.left, paper_group.right
        if left is None or right is None:
            raise ValueError(
                "expected a scenario: --group NAME, --left N --right M (vehicle amounts on the "
                "rings), --sumocfg FILE, or --net FILE --routes FILE"
            )
        label = paper_group.group if paper_group else ""
        return ScenarioChoice(RingScenario(left, right, label=label), paper_group)
    scenario = open_net_scenario(
        sumocfg=sumocfg,
        net=net,
        routes=routes,
        additional=additional,
        tls=tls,
        begin=begin,
        end=end,
        warmup=warmup,
        duration=duration,
    )
    return ScenarioChoice(scenario, None)


def net_row(result: RunResult) -> dict[str, Any]:
    """One machine-readable row of a net run (the keys of :data:`NET_ROW_KEYS` and more)."""
    m = result.metrics.to_dict()
    c = result.config
    sensor = None if c.controller in ("fixed", "webster-fixed") else c.sensor
    return {
        "scenario": result.label,
        "controller": c.controller,
        "sensor": sensor,
        "seed": c.seed,
        "duration_s": result.period_s[1] - result.period_s[0],
        **m,
        "guard_violations": result.guard_violations,
        "service_overrides": result.service_overrides,
        "counting_accuracy": result.counting_accuracy,
        "mean_cycle_s": result.mean_cycle_s,
        "n_cycles": len(result.cycles),
        "initial_greens_s": list(result.greens_s),
        "controller_params": result.controller_params,
        "qmax_veh_h": c.qmax_veh_h,
        "junction": result.junction,
        "vision": result.vision,
        "wall_s": result.wall_s,
    }


def simulate_one(choice: ScenarioChoice, config: RunConfig) -> tuple[RunResult, dict[str, Any]]:
    """Run the scenario and return the result and its row."""
    from signalsight.experiments.paper.reproduce import row_for

    scenario = choice.scenario
    if isinstance(scenario, RingScenario):
        if config.fixed_greens_s is not None and len(config.fixed_greens_s) != 2:
            raise ValueError(
                f"--greens expects two green times on the rings, got {len(config.fixed_greens_s)}"
            )
        result = run(scenario, config)
        return result, _with_tls_check(result, row_for(choice.group, result))
    result = run(scenario, config)
    return result, _with_tls_check(result, net_row(result))


def _metric_key(metric: str | None, ring: bool) -> str:
    """The row key ``--metric`` names, checked before the run (one line if it is not one)."""
    from dataclasses import fields

    from signalsight.sim.metrics import METRIC_ALIASES, RunMetrics, metric_key
    from signalsight.sim.trips import TripMetrics

    key = metric_key(metric) or ("sumo_time_loss_per_pass_s" if ring else "mean_time_loss_s")
    known = [f.name for f in fields(RunMetrics if ring else TripMetrics)]
    if key not in known or key in ("passes_per_lane",):
        where = "the rings" if ring else "a SUMO junction"
        raise ValueError(
            f"--metric {metric!r} is not a measure of {where}: expected "
            f"{', '.join([*METRIC_ALIASES, *known]) if not ring else ', '.join(known)}"
        )
    return key


def _with_tls_check(result: RunResult, row: dict[str, Any]) -> dict[str, Any]:
    return row if result.tls_check is None else {**row, "tls_check": result.tls_check}


@dataclass(frozen=True)
class SimulateOptions:
    """The ``simulate`` options (the command line's, parsed)."""

    left: int | None = None
    right: int | None = None
    group: str | None = None
    sumocfg: Path | None = None
    net: Path | None = None
    routes: Sequence[Path] | None = None
    additional: Sequence[Path] | None = None
    tls: str | None = None
    begin: float | None = None
    end: float | None = None
    warmup: float = 0.0
    controller: str = "smart"
    controller_option: tuple[tuple[str, Any], ...] = ()
    greens: tuple[float, ...] | None = None
    qmax: str | None = None
    duration: float | None = None
    seed: int = 0
    formula: str = "paper"
    drivers: str = "paper"
    min_amber: float = 3.0
    min_all_red: float = 0.0
    event_log: Path | None = None
    sensor: str = "vision"
    backend: str = "bundled"
    detector_option: tuple[tuple[str, Any], ...] = ()
    condition: str = "day"
    miss_rate: float = 0.0
    latency: float = 0.0
    video: Path | None = None
    check_tls_states: bool = False
    tls_states: Path | None = None
    hires_log: Path | None = None
    rules: str = "paper"
    metric: str | None = None


@dataclass(frozen=True)
class SimulateRun:
    """What ``simulate`` ran, its result and row, and the timeline figure it wrote."""

    choice: ScenarioChoice
    result: RunResult
    row: dict[str, Any]
    written: list[Path]


def simulate_from_options(
    o: SimulateOptions, on_start: Callable[[str], None] | None = None
) -> SimulateRun:
    """Check the options, run the scenario (``on_start(what)`` once it is checked) and, with
    ``--video``, write the run's signal timeline figure.

    Raises:
        ValueError: a bad option or scenario (the message names it).
    """
    from signalsight.experiments.detectors import vision_config
    from signalsight.experiments.paper.qmax import resolve_qmax

    choice = scenario_from_options(
        group=o.group,
        left=o.left,
        right=o.right,
        sumocfg=o.sumocfg,
        net=o.net,
        routes=o.routes or (),
        additional=o.additional or (),
        tls=o.tls,
        begin=o.begin,
        end=o.end,
        warmup=o.warmup,
        duration=o.duration,
    )
    if not choice.is_ring and o.drivers != "paper":
        raise ValueError("--drivers applies to the rings only; a net's drivers are its vTypes")
    fixed = o.greens or (choice.group.fixed_greens_s if choice.group else None)
    if o.qmax is None and not choice.is_ring:
        qmax_veh_h, source = DEFAULT_NET_QMAX_VEH_H, "default (1800 veh/h per lane)"
    else:
        q = resolve_qmax(o.qmax or "paper")
        qmax_veh_h, source = q.qmax_veh_h, q.source
    vision = vision_config(o.backend, o.detector_option, o.condition)
    config = RunConfig(
        controller=o.controller,
        duration_s=900.0 if o.duration is None else o.duration,
        seed=o.seed,
        fixed_greens_s=fixed,
        qmax_veh_h=qmax_veh_h,
        qmax_source=source,
        formula=o.formula,
        event_log=None if o.event_log is None else str(o.event_log),
        sensor=o.sensor,
        vision=replace(vision, miss_rate=o.miss_rate, latency_s=o.latency),
        video_dir=None if o.video is None else str(o.video),
        drivers=o.drivers,
        controller_options=tuple(o.controller_option),
        min_amber_s=o.min_amber,
        min_all_red_s=o.min_all_red,
        check_tls=o.check_tls_states or o.tls_states is not None,
        tls_states=None if o.tls_states is None else str(o.tls_states),
        hires_log=None if o.hires_log is None else str(o.hires_log),
        rule_set=o.rules,
    )
    metric = _metric_key(o.metric, choice.is_ring)
    if on_start is not None:
        on_start(f"simulating {choice.title}, {o.controller} control, {o.sensor} sensor")
    result, row = simulate_one(choice, config)
    row = {**row, "rules": o.rules, "metric": metric, "metric_value": row.get(metric)}
    written = []
    if o.video is not None and result.transitions:
        written.append(_timeline(choice, config, result, row, o.video))
    return SimulateRun(choice, result, row, written)


def _timeline(
    choice: ScenarioChoice, c: RunConfig, result: RunResult, row: dict[str, Any], out: Path
) -> Path:
    from signalsight.experiments.paper.timeline import timeline_figure

    tag = (f"{result.left}-{result.right}" if choice.is_ring else str(result.label)) + (
        f"_{c.controller}_{c.sensor}"
    )
    run = {
        **result.to_dict(),
        "transitions": result.transitions,
        "plans": result.plans,
        "cycles": result.cycles,
    }
    title = f"{row.get('group') or row.get('scenario')}: {c.controller} control ({c.sensor} sensor)"
    return timeline_figure(run, out / f"timeline_{tag}.png", title=title)
